//! APA-style numbers and sentences, in the manner the MienCap paper reports its results:
//! "the main effect of method was significant, F(2, 22) = 26.53, p < .001, ηp² = .71", with
//! Greenhouse-Geisser-corrected df marked `*`.

use crate::anova::EffectResult;
use crate::design::CellMeans;
use crate::posthoc::Pairwise;
use protocols::model::Factor;

use super::{ALPHA, Measure};

/// A number with `digits` decimals (F, df, means and SDs of ratings).
pub fn decimal(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "n/a".into()
    }
}

/// A quantity that cannot exceed 1 (p, η², ε, W, a proportion): no leading zero, as APA asks.
pub fn bounded(x: f64, digits: usize) -> String {
    decimal(x, digits).replacen("0.", ".", 1)
}

/// `= .034` or `< .001`, for running text.
pub fn p_value(p: f64) -> String {
    if p < 0.001 {
        "< .001".into()
    } else {
        format!("= {}", bounded(p, 3))
    }
}

/// `.034` or `<.001`, for a table cell.
pub fn p_cell(p: f64) -> String {
    if p < 0.001 {
        "<.001".into()
    } else {
        bounded(p, 3)
    }
}

/// The p-value to report: Greenhouse-Geisser's when sphericity cannot be assumed.
pub fn reported_p(e: &EffectResult) -> f64 {
    match (&e.corrected, e.gg_applied) {
        (Some(c), true) => c.gg.p,
        _ => e.p,
    }
}

pub fn df_text(e: &EffectResult) -> String {
    match (&e.corrected, e.gg_applied) {
        (Some(c), true) => format!("{}, {}", decimal(c.gg.df1, 3), decimal(c.gg.df2, 3)),
        _ => format!("{}, {}", e.df1, e.df2),
    }
}

fn effect_words(effect: &str) -> String {
    let parts: Vec<&str> = effect.split(':').collect();
    if parts.len() == 1 {
        format!("the main effect of {effect}")
    } else {
        format!("the {} interaction", parts.join(" × "))
    }
}

fn capitalise(s: &str) -> String {
    let mut chars = s.chars();
    chars.next().map_or(String::new(), |c| {
        c.to_uppercase().collect::<String>() + chars.as_str()
    })
}

/// One sentence per effect, then the Bonferroni comparisons of significant effects.
pub fn sentences(
    effects: &[EffectResult],
    comparisons: &[Pairwise],
    data: &CellMeans,
    method: &Factor,
    measure: Measure,
) -> Vec<String> {
    let mut out = Vec::new();
    for e in effects {
        let p = reported_p(e);
        let verdict = if p < ALPHA {
            "was significant"
        } else {
            "was not significant"
        };
        let star = if e.gg_applied { "*" } else { "" };
        out.push(format!(
            "{} {verdict}, F({}) = {}, p {}{star}, ηp² = {}.",
            capitalise(&effect_words(&e.effect)),
            df_text(e),
            decimal(e.f, 2),
            p_value(p),
            bounded(e.partial_eta_sq, 2)
        ));
        if let Some(note) = &e.mauchly_note {
            out.push(format!(
                "Mauchly's test for {} is {note}; the Greenhouse-Geisser correction is reported.",
                e.effect
            ));
        } else if let Some(m) = &e.mauchly
            && m.p < ALPHA
        {
            out.push(format!(
                "Mauchly's test indicated that sphericity was violated for {}, χ²({}) = {}, p {}.",
                e.effect,
                m.df,
                decimal(m.chi2, 2),
                p_value(m.p)
            ));
        }
    }
    // Main-effect comparisons, with the marginal means, for each factor compared.
    for (index, factor) in data.factors.iter().enumerate() {
        let pairs: Vec<&Pairwise> = comparisons
            .iter()
            .filter(|p| p.factor == factor.name && p.within_level_of.is_none())
            .collect();
        if pairs.is_empty() {
            continue;
        }
        let means = data.marginal(&[index]);
        let mean_of = |level: &str| {
            factor
                .levels
                .iter()
                .position(|l| l == level)
                .map_or(f64::NAN, |i| means.column(i).mean())
        };
        let name_of = |level: &str| {
            if factor.name == method.name {
                method
                    .levels
                    .iter()
                    .find(|l| l.name == level)
                    .map_or(level.to_owned(), |l| l.label.clone())
            } else {
                level.to_owned()
            }
        };
        let mean_text = |x: f64| {
            if measure == Measure::Recognition {
                bounded(x, 3)
            } else {
                decimal(x, 2)
            }
        };
        let parts: Vec<String> = pairs
            .iter()
            .map(|p| {
                let relation = if p.p_bonf < ALPHA {
                    if p.mean_diff < 0.0 {
                        "was significantly lower than"
                    } else {
                        "was significantly higher than"
                    }
                } else {
                    "did not differ significantly from"
                };
                format!(
                    "{} (M = {}) {relation} {} (M = {}), p {}",
                    name_of(&p.a),
                    mean_text(mean_of(&p.a)),
                    name_of(&p.b),
                    mean_text(mean_of(&p.b)),
                    p_value(p.p_bonf)
                )
            })
            .collect();
        out.push(format!(
            "Bonferroni post-hoc comparisons of {}: {}.",
            factor.name,
            parts.join("; ")
        ));
    }
    let simple = comparisons
        .iter()
        .filter(|p| p.within_level_of.is_some() && p.p_bonf < ALPHA)
        .count();
    if simple > 0 {
        out.push(format!("Simple-effects comparisons (Bonferroni within each level) found {simple} significant pair(s); see the pairwise table."));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apa_numbers() {
        assert_eq!(decimal(0.531, 2), "0.53");
        assert_eq!(decimal(26.5312, 2), "26.53");
        assert_eq!(bounded(0.7123, 2), ".71");
        assert_eq!(p_value(0.0004), "< .001");
        assert_eq!(p_value(0.0689), "= .069");
        assert_eq!(p_cell(0.43), ".430");
        assert_eq!(decimal(f64::NAN, 2), "n/a");
    }

    #[test]
    fn effect_words_read_like_the_paper() {
        assert_eq!(
            capitalise(&effect_words("method")),
            "The main effect of method"
        );
        assert_eq!(
            effect_words("character:method"),
            "the character × method interaction"
        );
    }
}
