//! Model formulas as lme4 users write them (here so that a protocol's mixed models are checked
//! when it loads, and `analysis mixed` reads the same syntax) (Bates et al. 2015, J. Stat. Softw. 67(1), §2.1; R's
//! `?formula`): `y ~ a * b + x + (1 + a | participant) + (1 | item)`.
//!
//! Parsed by hand (a formula is a dozen tokens; no parser crate reads R's formula language):
//! `+` adds terms, `a:b` is an interaction, `a * b` is `a + b + a:b`, `( … )` groups, `1`/`0`
//! keep or drop the intercept, `factor(x)` reads a numeric column as a factor, `(terms | g)` is a
//! correlated random-effects term of grouping factor `g` and `(terms || g)` lme4's uncorrelated
//! form: `(1 + x || g)` is `(1 | g) + (0 + x | g)` — for a factor `x` that is one block of
//! indicator columns, correlated among themselves, exactly as lme4 expands it. The response is a
//! column, or `cbind(successes, failures)` for binomial counts, where `failures` may be
//! `total - successes`.

use std::fmt;

/// A variable as it enters a term.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Variable {
    /// The column.
    pub column: String,
    /// `factor(column)`: read as a factor even if every value is a number.
    pub as_factor: bool,
}

/// A model term: the interaction of its variables, in formula order; no variables is the
/// intercept.
pub type Term = Vec<Variable>;

/// The right-hand side of a (fixed or random) model part.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Terms {
    pub intercept: bool,
    /// Ordered as R orders them: by degree (main effects first), then by appearance.
    pub terms: Vec<Term>,
}

/// A random-effects term `(terms | group)`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RandomTerm {
    pub terms: Terms,
    pub group: String,
    /// As written, for messages and output (`1 + cond | participant`).
    pub text: String,
}

/// The response of the model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Response {
    /// One column: a number (linear model) or 0/1 (binomial).
    Column(String),
    /// `cbind(successes, failures)`; `failures` is a column, or `total - successes` given as
    /// `Difference { total, minus }`.
    Counts {
        successes: String,
        failures: Failures,
    },
}

/// The second argument of `cbind`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Failures {
    Column(String),
    Difference { total: String, minus: String },
}

/// A parsed formula.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Formula {
    pub response: Response,
    pub fixed: Terms,
    /// lme4's order: `||` terms expanded; sorted later by the number of group levels.
    pub random: Vec<RandomTerm>,
    pub text: String,
}

impl Formula {
    /// Every column the formula reads, in order of appearance.
    pub fn columns(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        let mut add = |c: &str| {
            if !out.iter().any(|o| o == c) {
                out.push(c.to_owned());
            }
        };
        match &self.response {
            Response::Column(c) => add(c),
            Response::Counts {
                successes,
                failures,
            } => {
                add(successes);
                match failures {
                    Failures::Column(f) => add(f),
                    Failures::Difference { total, .. } => add(total),
                }
            }
        }
        for term in self
            .fixed
            .terms
            .iter()
            .chain(self.random.iter().flat_map(|r| r.terms.terms.iter()))
        {
            for v in term {
                add(&v.column);
            }
        }
        for r in &self.random {
            add(&r.group);
        }
        out
    }
}

/// A formula that cannot be read: what, and where (1-based character column of the formula).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FormulaError {
    pub column: usize,
    pub message: String,
}

impl fmt::Display for FormulaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "formula, column {}: {}", self.column, self.message)
    }
}

impl std::error::Error for FormulaError {}

#[derive(Debug, Clone, PartialEq)]
enum Token {
    Name(String),
    Number(String),
    Symbol(&'static str),
}

fn tokenize(text: &str) -> Result<Vec<(Token, usize)>, FormulaError> {
    let chars: Vec<char> = text.chars().collect();
    let mut tokens = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let column = i + 1;
        if c.is_whitespace() {
            i += 1;
        } else if c == '`' {
            let end = chars[i + 1..]
                .iter()
                .position(|&d| d == '`')
                .ok_or(FormulaError {
                    column,
                    message: "a back-quoted name is not closed\n  help: close it with `".into(),
                })?;
            tokens.push((
                Token::Name(chars[i + 1..i + 1 + end].iter().collect()),
                column,
            ));
            i += end + 2;
        } else if c.is_alphabetic() || c == '_' || c == '.' {
            let start = i;
            while i < chars.len()
                && (chars[i].is_alphanumeric() || chars[i] == '_' || chars[i] == '.')
            {
                i += 1;
            }
            tokens.push((Token::Name(chars[start..i].iter().collect()), column));
        } else if c.is_ascii_digit() {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                i += 1;
            }
            tokens.push((Token::Number(chars[start..i].iter().collect()), column));
        } else {
            let two: String = chars[i..(i + 2).min(chars.len())].iter().collect();
            let symbol = if two == "||" {
                "||"
            } else {
                match c {
                    '~' => "~",
                    '+' => "+",
                    '-' => "-",
                    '*' => "*",
                    ':' => ":",
                    '|' => "|",
                    '(' => "(",
                    ')' => ")",
                    ',' => ",",
                    '/' => "/",
                    '^' => "^",
                    _ => {
                        return Err(FormulaError {
                            column,
                            message: format!(
                                "`{c}` is not part of a model formula\n  help: terms are column names joined by +, * and :, random effects are (terms | group)"
                            ),
                        });
                    }
                }
            };
            i += symbol.len();
            tokens.push((Token::Symbol(symbol), column));
        }
    }
    Ok(tokens)
}

struct Parser<'a> {
    tokens: Vec<(Token, usize)>,
    at: usize,
    text: &'a str,
}

/// A parsed right-hand-side piece: fixed terms (with intercept flags) and random terms.
#[derive(Debug, Default)]
struct Piece {
    terms: Vec<Term>,
    /// `Some(true)` for a `1`, `Some(false)` for a `0` or `- 1`.
    intercept: Option<bool>,
    random: Vec<RandomTerm>,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Token> {
        self.tokens.get(self.at).map(|(t, _)| t)
    }

    fn column(&self) -> usize {
        self.tokens
            .get(self.at)
            .map_or(self.text.chars().count() + 1, |(_, c)| *c)
    }

    fn error<T>(&self, message: impl Into<String>) -> Result<T, FormulaError> {
        Err(FormulaError {
            column: self.column(),
            message: message.into(),
        })
    }

    fn is(&self, symbol: &str) -> bool {
        matches!(self.peek(), Some(Token::Symbol(s)) if *s == symbol)
    }

    fn expect(&mut self, symbol: &str) -> Result<(), FormulaError> {
        if self.is(symbol) {
            self.at += 1;
            Ok(())
        } else {
            self.error(format!("expected `{symbol}` here"))
        }
    }

    fn name(&mut self) -> Result<String, FormulaError> {
        match self.peek().cloned() {
            Some(Token::Name(n)) => {
                self.at += 1;
                Ok(n)
            }
            _ => self.error("expected a column name here"),
        }
    }

    /// `a + b - 1 …`
    fn sum(&mut self) -> Result<Piece, FormulaError> {
        let mut piece = Piece::default();
        let mut negative = false;
        loop {
            let part_column = self.column();
            let part = self.product()?;
            if negative {
                // Only `- 1` (and `- 0`) are meaningful to remove here.
                if part.intercept.is_some() && part.terms.is_empty() && part.random.is_empty() {
                    piece.intercept = Some(!part.intercept.unwrap_or(true));
                } else {
                    return Err(FormulaError {
                        column: part_column,
                        message: "only `- 1` (no intercept) can be subtracted in a formula\n  help: leave the term out instead".into(),
                    });
                }
            } else {
                if part.intercept.is_some() {
                    piece.intercept = part.intercept;
                }
                for term in part.terms {
                    if !piece.terms.contains(&term) {
                        piece.terms.push(term);
                    }
                }
                piece.random.extend(part.random);
            }
            if self.is("+") {
                self.at += 1;
                negative = false;
            } else if self.is("-") {
                self.at += 1;
                negative = true;
            } else {
                return Ok(piece);
            }
        }
    }

    /// `a * b : c`
    fn product(&mut self) -> Result<Piece, FormulaError> {
        let mut left = self.atom()?;
        loop {
            let crossed = if self.is("*") {
                true
            } else if self.is(":") {
                false
            } else if self.is("/") || self.is("^") {
                return self.error("`/` and `^` are not supported in formulas\n  help: write nesting as a:b (or (1 | a:b) is not supported either: make one column of the combined groups) and powers as explicit interactions");
            } else {
                return Ok(left);
            };
            let operator_column = self.column();
            self.at += 1;
            let right = self.atom()?;
            if !left.random.is_empty() || !right.random.is_empty() {
                return Err(FormulaError {
                    column: operator_column,
                    message: "a random-effects term cannot be multiplied\n  help: add it with +"
                        .into(),
                });
            }
            let mut terms: Vec<Term> = Vec::new();
            if crossed {
                terms.extend(left.terms.iter().cloned());
                terms.extend(right.terms.iter().cloned());
            }
            for a in &left.terms {
                for b in &right.terms {
                    let mut joined = a.clone();
                    for v in b {
                        if !joined.contains(v) {
                            joined.push(v.clone());
                        }
                    }
                    terms.push(joined);
                }
            }
            let mut unique: Vec<Term> = Vec::new();
            for t in terms {
                if !unique.iter().any(|u| same_term(u, &t)) {
                    unique.push(t);
                }
            }
            left = Piece {
                terms: unique,
                intercept: None,
                random: Vec::new(),
            };
        }
    }

    fn atom(&mut self) -> Result<Piece, FormulaError> {
        let column = self.column();
        match self.peek().cloned() {
            Some(Token::Number(n)) => {
                self.at += 1;
                match n.as_str() {
                    "1" => Ok(Piece {
                        intercept: Some(true),
                        ..Piece::default()
                    }),
                    "0" => Ok(Piece {
                        intercept: Some(false),
                        ..Piece::default()
                    }),
                    _ => Err(FormulaError {
                        column,
                        message: format!(
                            "the number {n} cannot be a term\n  help: 1 keeps the intercept, 0 drops it"
                        ),
                    }),
                }
            }
            Some(Token::Name(name)) => {
                self.at += 1;
                if self.is("(") {
                    if name != "factor" {
                        return Err(FormulaError {
                            column,
                            message: format!(
                                "unknown function `{name}` in the formula\n  help: only factor(column) is understood; compute other transformations as a column of the table"
                            ),
                        });
                    }
                    self.at += 1;
                    let inner = self.name()?;
                    self.expect(")")?;
                    return Ok(Piece {
                        terms: vec![vec![Variable {
                            column: inner,
                            as_factor: true,
                        }]],
                        ..Piece::default()
                    });
                }
                Ok(Piece {
                    terms: vec![vec![Variable {
                        column: name,
                        as_factor: false,
                    }]],
                    ..Piece::default()
                })
            }
            Some(Token::Symbol("(")) => {
                self.at += 1;
                let start = self.at;
                let inner = self.sum()?;
                if self.is("|") || self.is("||") {
                    let uncorrelated = self.is("||");
                    if !inner.random.is_empty() {
                        return self.error("random-effects terms cannot be nested");
                    }
                    self.at += 1;
                    let group_column = self.column();
                    let group = self.name()?;
                    if self.is(":") || self.is("/") {
                        return Err(FormulaError {
                            column: group_column,
                            message: format!(
                                "a grouping factor must be one column (`{group}`)\n  help: make a column of the combined groups, e.g. participant_item"
                            ),
                        });
                    }
                    let text = self.text_between(start, self.at);
                    self.expect(")")?;
                    let intercept = inner.intercept.unwrap_or(true);
                    let terms = order_terms(inner.terms);
                    let mut random = Vec::new();
                    if uncorrelated {
                        if intercept {
                            random.push(RandomTerm {
                                terms: Terms {
                                    intercept: true,
                                    terms: Vec::new(),
                                },
                                group: group.clone(),
                                text: format!("1 | {group}"),
                            });
                        }
                        for term in terms {
                            random.push(RandomTerm {
                                text: format!("0 + {} | {group}", term_name(&term)),
                                terms: Terms {
                                    intercept: false,
                                    terms: vec![term],
                                },
                                group: group.clone(),
                            });
                        }
                    } else {
                        random.push(RandomTerm {
                            terms: Terms { intercept, terms },
                            group,
                            text,
                        });
                    }
                    return Ok(Piece {
                        random,
                        ..Piece::default()
                    });
                }
                self.expect(")")?;
                Ok(inner)
            }
            Some(Token::Symbol(s)) => Err(FormulaError {
                column,
                message: format!("expected a term, found `{s}`"),
            }),
            None => self.error("the formula ends where a term was expected"),
        }
    }

    fn text_between(&self, from: usize, to: usize) -> String {
        let start = self.tokens.get(from).map_or(0, |(_, c)| c - 1);
        let end = self
            .tokens
            .get(to)
            .map_or(self.text.chars().count(), |(_, c)| c - 1);
        self.text
            .chars()
            .skip(start)
            .take(end - start)
            .collect::<String>()
            .trim()
            .to_owned()
    }
}

fn same_term(a: &Term, b: &Term) -> bool {
    a.len() == b.len() && a.iter().all(|v| b.contains(v))
}

/// R's term order: by degree, then by first appearance.
fn order_terms(terms: Vec<Term>) -> Vec<Term> {
    let mut indexed: Vec<(usize, Term)> = terms.into_iter().enumerate().collect();
    indexed.sort_by_key(|(i, t)| (t.len(), *i));
    indexed.into_iter().map(|(_, t)| t).collect()
}

/// `a:b` as R names a term.
pub fn term_name(term: &Term) -> String {
    if term.is_empty() {
        return "(Intercept)".into();
    }
    term.iter()
        .map(|v| v.column.as_str())
        .collect::<Vec<_>>()
        .join(":")
}

/// Parses `response ~ terms`.
pub fn parse(text: &str) -> Result<Formula, FormulaError> {
    let tokens = tokenize(text)?;
    let mut parser = Parser {
        tokens,
        at: 0,
        text,
    };
    let response = parse_response(&mut parser)?;
    parser.expect("~")?;
    let piece = parser.sum()?;
    if parser.at < parser.tokens.len() {
        return parser.error(
            "unexpected text after the formula's end\n  help: is a parenthesis unbalanced?",
        );
    }
    for random in &piece.random {
        if random.terms.terms.is_empty() && !random.terms.intercept {
            return Err(FormulaError {
                column: 1,
                message: format!("the random-effects term ({}) has no effects", random.text),
            });
        }
    }
    Ok(Formula {
        response,
        fixed: Terms {
            intercept: piece.intercept.unwrap_or(true),
            terms: order_terms(piece.terms),
        },
        random: piece.random,
        text: text.trim().to_owned(),
    })
}

fn parse_response(parser: &mut Parser<'_>) -> Result<Response, FormulaError> {
    let column = parser.column();
    let name = parser.name()?;
    if !parser.is("(") {
        return Ok(Response::Column(name));
    }
    if name != "cbind" {
        return Err(FormulaError {
            column,
            message: format!(
                "unknown function `{name}` in the response\n  help: the response is a column, or cbind(successes, failures) for binomial counts"
            ),
        });
    }
    parser.at += 1;
    let successes = parser.name()?;
    parser.expect(",")?;
    let first = parser.name()?;
    let failures = if parser.is("-") {
        parser.at += 1;
        let minus = parser.name()?;
        Failures::Difference {
            total: first,
            minus,
        }
    } else {
        Failures::Column(first)
    };
    if let Failures::Difference { minus, .. } = &failures
        && *minus != successes
    {
        return parser.error(format!(
            "cbind's second argument may be `total - {successes}`, not `- {minus}`"
        ));
    }
    parser.expect(")")?;
    Ok(Response::Counts {
        successes,
        failures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(terms: &Terms) -> Vec<String> {
        terms.terms.iter().map(term_name).collect()
    }

    #[test]
    fn crossing_expands_and_orders_terms_as_r() {
        let f = parse("correct ~ method * character + emotion + (1 | participant) + (1 | item)")
            .expect("parses");
        assert_eq!(f.response, Response::Column("correct".into()));
        assert!(f.fixed.intercept);
        assert_eq!(
            names(&f.fixed),
            ["method", "character", "emotion", "method:character"]
        );
        assert_eq!(f.random.len(), 2);
        assert_eq!(f.random[1].group, "item");
        let g = parse("y ~ (a + b) * c").expect("parses");
        assert_eq!(names(&g.fixed), ["a", "b", "c", "a:c", "b:c"]);
        let h = parse("y ~ a*b*c").expect("parses");
        assert_eq!(
            names(&h.fixed),
            ["a", "b", "c", "a:b", "a:c", "b:c", "a:b:c"]
        );
    }

    #[test]
    fn double_bars_split_as_lme4_does() {
        let f = parse("Reaction ~ Days + (Days || Subject)").expect("parses");
        assert_eq!(f.random.len(), 2);
        assert!(f.random[0].terms.intercept && f.random[0].terms.terms.is_empty());
        assert!(!f.random[1].terms.intercept);
        assert_eq!(names(&f.random[1].terms), ["Days"]);
        let g = parse("y ~ 1 + (0 + x | g)").expect("parses");
        assert!(!g.random[0].terms.intercept);
        assert_eq!(g.random[0].text, "0 + x | g");
    }

    #[test]
    fn counts_and_factor_and_intercept() {
        let f = parse("cbind(incidence, size - incidence) ~ factor(period) + (1 | herd)")
            .expect("parses");
        assert_eq!(
            f.response,
            Response::Counts {
                successes: "incidence".into(),
                failures: Failures::Difference {
                    total: "size".into(),
                    minus: "incidence".into()
                }
            }
        );
        assert!(f.fixed.terms[0][0].as_factor);
        assert!(!parse("y ~ 0 + a").expect("parses").fixed.intercept);
        assert!(!parse("y ~ a - 1").expect("parses").fixed.intercept);
    }

    #[test]
    fn mistakes_are_located() {
        let e = parse("y ~ log(x) + (1 | g)").expect_err("unknown function");
        assert_eq!(e.column, 5);
        assert!(e.message.contains("unknown function `log`"), "{e}");
        assert!(parse("y ~ a + (1 | g").is_err());
        assert!(parse("y ~ a ++").is_err());
        let e = parse("y ~ a + (1 | g:h)").expect_err("compound group");
        assert!(e.message.contains("one column"), "{e}");
        let e = parse("y ~ a / b").expect_err("nesting");
        assert!(e.message.contains("not supported"), "{e}");
        assert!(parse("cbind(a, n - b) ~ x").is_err());
    }
}
