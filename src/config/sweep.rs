//! Swept fields of a parsed configuration: a sweep path (`spring[*].stiffness_n_m`) resolved
//! once to the places in the base file where its numbers are written, and the parsed raw
//! mirror of the base set at those places for each study point. The base is read and parsed
//! once; a point is a copy of the raw mirror with its swept numbers replaced, validated like
//! the file itself, so an error names the base file's line of the swept field.

use std::ops::Range;
use toml::Spanned;
use toml_edit::{Item, TableLike, Value};

/// One number of a raw configuration, where it is written in its file.
pub enum Leaf<'a> {
    /// A real number.
    Float(&'a mut Spanned<f64>),
    /// A signed integer (counts, delays).
    Int(&'a mut Spanned<i64>),
    /// An unsigned integer (seeds).
    UInt(&'a mut Spanned<u64>),
}

impl Leaf<'_> {
    fn span(&self) -> Range<usize> {
        match self {
            Leaf::Float(s) => s.span(),
            Leaf::Int(s) => s.span(),
            Leaf::UInt(s) => s.span(),
        }
    }

    /// Sets the number; an integer field takes only whole values within its range.
    fn set(&mut self, v: f64) -> Result<(), String> {
        match self {
            Leaf::Float(s) => *s.get_mut() = v,
            Leaf::Int(s) => {
                if v.fract() != 0.0 || !(-9.0e15..=9.0e15).contains(&v) {
                    return Err(format!(
                        "{v} is not a whole number (the field is an integer)"
                    ));
                }
                *s.get_mut() = v as i64;
            }
            Leaf::UInt(s) => {
                if v.fract() != 0.0 || !(0.0..=9.0e15).contains(&v) {
                    return Err(format!(
                        "{v} is not a non-negative whole number (the field is an integer)"
                    ));
                }
                *s.get_mut() = v as u64;
            }
        }
        Ok(())
    }
}

/// The numbers a raw configuration section holds, for setting swept values in place.
pub trait Leaves {
    /// Appends every number of `self` to `out`.
    fn leaves<'a>(&'a mut self, out: &mut Vec<Leaf<'a>>);
}

impl Leaves for Spanned<f64> {
    fn leaves<'a>(&'a mut self, out: &mut Vec<Leaf<'a>>) {
        out.push(Leaf::Float(self));
    }
}

impl Leaves for Spanned<i64> {
    fn leaves<'a>(&'a mut self, out: &mut Vec<Leaf<'a>>) {
        out.push(Leaf::Int(self));
    }
}

impl Leaves for Spanned<u64> {
    fn leaves<'a>(&'a mut self, out: &mut Vec<Leaf<'a>>) {
        out.push(Leaf::UInt(self));
    }
}

impl<T: Leaves> Leaves for Spanned<T> {
    fn leaves<'a>(&'a mut self, out: &mut Vec<Leaf<'a>>) {
        self.get_mut().leaves(out);
    }
}

impl<T: Leaves> Leaves for Option<T> {
    fn leaves<'a>(&'a mut self, out: &mut Vec<Leaf<'a>>) {
        if let Some(x) = self {
            x.leaves(out);
        }
    }
}

impl<T: Leaves> Leaves for Vec<T> {
    fn leaves<'a>(&'a mut self, out: &mut Vec<Leaf<'a>>) {
        for x in self {
            x.leaves(out);
        }
    }
}

impl<T: Leaves, const N: usize> Leaves for [T; N] {
    fn leaves<'a>(&'a mut self, out: &mut Vec<Leaf<'a>>) {
        for x in self {
            x.leaves(out);
        }
    }
}

/// Implements [`Leaves`] for a raw struct from the list of its fields that hold numbers.
macro_rules! leaves {
    ($t:ty: $($f:ident),* $(,)?) => {
        impl $crate::config::sweep::Leaves for $t {
            fn leaves<'a>(&'a mut self, out: &mut Vec<$crate::config::sweep::Leaf<'a>>) {
                $( $crate::config::sweep::Leaves::leaves(&mut self.$f, out); )*
            }
        }
    };
}
pub(crate) use leaves;

/// Sets every number of `raw` written at one of `spans` to `v`; returns how many were set.
pub fn set_at<T: Leaves>(raw: &mut T, spans: &[Range<usize>], v: f64) -> Result<usize, String> {
    let mut all = Vec::new();
    raw.leaves(&mut all);
    let mut n = 0;
    for mut leaf in all {
        if spans.contains(&leaf.span()) {
            leaf.set(v)?;
            n += 1;
        }
    }
    Ok(n)
}

/// The places (byte ranges in `src`) of the numbers a sweep path addresses. Path segments are
/// separated by `.`; `name[i]` picks element `i` of an array (of tables or of numbers),
/// `name[*]` all of them, `name[=label]` the table whose `name` key is `label`.
pub fn resolve(doc: &toml_edit::ImDocument<&str>, path: &str) -> Vec<Range<usize>> {
    let segs: Vec<&str> = path.split('.').collect();
    let mut out = Vec::new();
    table(doc.as_table(), &segs, &mut out);
    out
}

fn table(t: &dyn TableLike, segs: &[&str], out: &mut Vec<Range<usize>>) {
    let Some((first, rest)) = segs.split_first() else {
        return;
    };
    let (name, sel) = match first.find('[') {
        Some(i) if first.ends_with(']') => (&first[..i], Some(&first[i + 1..first.len() - 1])),
        _ => (*first, None),
    };
    let Some(item) = t.get(name) else {
        return;
    };
    match sel {
        None => item_at(item, rest, out),
        Some(sel) => {
            let pick = |i: usize, name: Option<&str>| match sel {
                "*" => true,
                s if s.starts_with('=') => name == Some(&s[1..]),
                s => s.parse::<usize>().ok() == Some(i),
            };
            match item {
                Item::ArrayOfTables(a) => {
                    for (i, e) in a.iter().enumerate() {
                        let nm = e.get("name").and_then(|x| x.as_str());
                        if pick(i, nm) {
                            table(e, rest, out);
                        }
                    }
                }
                Item::Value(Value::Array(a)) => {
                    for (i, e) in a.iter().enumerate() {
                        let nm = e
                            .as_inline_table()
                            .and_then(|t| t.get("name"))
                            .and_then(|x| x.as_str());
                        if pick(i, nm) {
                            value_at(e, rest, out);
                        }
                    }
                }
                _ => {}
            }
        }
    }
}

fn item_at(item: &Item, rest: &[&str], out: &mut Vec<Range<usize>>) {
    match item {
        Item::Value(v) => value_at(v, rest, out),
        Item::Table(t) if !rest.is_empty() => table(t, rest, out),
        _ => {}
    }
}

fn value_at(v: &Value, rest: &[&str], out: &mut Vec<Range<usize>>) {
    match v {
        Value::Float(_) | Value::Integer(_) if rest.is_empty() => out.extend(v.span()),
        Value::InlineTable(t) if !rest.is_empty() => table(t, rest, out),
        _ => {}
    }
}
