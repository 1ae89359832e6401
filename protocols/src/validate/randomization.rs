//! `[randomization]`: the seed, the order, run and repeat constraints, the search budget.

use std::collections::BTreeMap;

use toml::Spanned;

use crate::diagnostic::{did_you_mean, suggestion_help};
use crate::format::{RawRandomization, Str};
use crate::model::{Factor, Order, Randomization, STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE};

use super::{CEILING_SCHEDULE_ATTEMPTS, DEFAULT_MAX_ATTEMPTS, DEFAULT_SEED, Validator};

impl Validator<'_> {
    pub(crate) fn randomization(
        &mut self,
        raw: Option<&RawRandomization>,
        factors: &[Factor],
    ) -> Option<Randomization> {
        let Some(raw) = raw else {
            return Some(Randomization {
                seed: DEFAULT_SEED,
                order: Order::Shuffle,
                max_run: BTreeMap::new(),
                max_attempts: DEFAULT_MAX_ATTEMPTS,
            });
        };
        let seed = match &raw.seed {
            None => DEFAULT_SEED,
            Some(s) => match u64::try_from(*s.get_ref()) {
                Ok(v) => v,
                Err(_) => {
                    self.error(
                        s.span(),
                        format!("seed must be a non-negative integer, found {}", s.get_ref()),
                        None,
                    );
                    return None;
                }
            },
        };
        let order = match raw.order.as_ref().map(|o| (o.get_ref().as_str(), o.span())) {
            None | Some(("shuffle", _)) => Order::Shuffle,
            Some(("fixed", _)) => Order::Fixed,
            Some((other, span)) => {
                self.error(
                    span,
                    format!("unknown order `{other}`"),
                    Some(suggestion_help(other, &["shuffle", "fixed"])),
                );
                return None;
            }
        };
        let mut attributes: Vec<&str> = factors.iter().map(|f| f.name.as_str()).collect();
        attributes.extend([STIMULUS_ID_ATTRIBUTE, STIMULUS_SET_ATTRIBUTE]);
        let mut max_run = BTreeMap::new();
        let check_attribute = |this: &mut Self, name: &Str| -> bool {
            if attributes.contains(&name.get_ref().as_str()) {
                return true;
            }
            let help = match did_you_mean(name.get_ref(), attributes.iter().copied()) {
                Some(best) => format!(
                    "did you mean `{best}`? constraints apply to factors, `stimulus_id` and `stimulus_set`"
                ),
                None => format!("constraints apply to: {}", attributes.join(", ")),
            };
            this.error(
                name.span(),
                format!(
                    "constraint on `{}`, which is neither a factor nor a trial attribute",
                    name.get_ref()
                ),
                Some(help),
            );
            false
        };
        for name in raw.no_repeat.iter().flat_map(|n| n.get_ref()) {
            if check_attribute(self, name) {
                max_run.insert(name.get_ref().clone(), 1);
            }
        }
        if let Some(runs) = &raw.max_run {
            for (name, length) in runs.get_ref() {
                if check_attribute(self, name)
                    && let Some(length) = self.positive(length, "max_run length")
                {
                    let entry = max_run.entry(name.get_ref().clone()).or_insert(length);
                    *entry = (*entry).min(length);
                }
            }
        }
        if order == Order::Fixed && !max_run.is_empty() {
            let span = raw.order.as_ref().map_or(0..0, Spanned::span);
            self.error(
                span,
                "order = \"fixed\" cannot satisfy run constraints",
                Some("use order = \"shuffle\" or remove no_repeat/max_run".to_owned()),
            );
        }
        let max_attempts = match &raw.max_attempts {
            None => DEFAULT_MAX_ATTEMPTS,
            Some(m) => {
                let n = self.positive(m, "max_attempts")?;
                if n > self.schedule_attempts {
                    self.error(
                        m.span(),
                        format!(
                            "max_attempts = {n} is more schedule search than allowed, {}",
                            self.schedule_attempts
                        ),
                        Some(format!(
                            "the default ({DEFAULT_MAX_ATTEMPTS}) finds orders for any satisfiable constraints seen so far; a design that really needs more sets [limits] schedule_attempts = N (at most {CEILING_SCHEDULE_ATTEMPTS})"
                        )),
                    );
                    return None;
                }
                n
            }
        };
        Some(Randomization {
            seed,
            order,
            max_run,
            max_attempts,
        })
    }
}
