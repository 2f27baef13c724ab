//! The message tables of `docs/PROTOCOL.md`, read as data: the message
//! list, each message's fields (offset, type, range, default), the nack
//! codes. What the conformance test builds its frames from and checks the
//! node's answers against.

use std::collections::BTreeMap;

/// `docs/PROTOCOL.md`.
pub fn protocol_doc() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/PROTOCOL.md");
    std::fs::read_to_string(path).expect("docs/PROTOCOL.md")
}

/// A Markdown table and the heading it stands under.
#[derive(Debug, Clone)]
pub struct Table {
    pub heading: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// The cell of `row` under the column named `name`.
    pub fn cell<'a>(&self, row: &'a [String], name: &str) -> Option<&'a str> {
        let i = self.header.iter().position(|h| h == name)?;
        row.get(i).map(String::as_str)
    }
}

fn cells(line: &str) -> Vec<String> {
    let inner = line.trim().trim_start_matches('|').trim_end_matches('|');
    inner.split('|').map(|c| c.trim().to_owned()).collect()
}

/// Every table of `doc`, in order.
pub fn tables(doc: &str) -> Vec<Table> {
    let mut out: Vec<Table> = Vec::new();
    let mut heading = String::new();
    let mut current: Option<Table> = None;
    for line in doc.lines() {
        let t = line.trim();
        if t.starts_with('#') {
            heading = t.trim_start_matches('#').trim().to_owned();
        }
        if t.starts_with('|') {
            match current.as_mut() {
                None => {
                    current = Some(Table {
                        heading: heading.clone(),
                        header: cells(t),
                        rows: Vec::new(),
                    })
                }
                Some(table) => {
                    let row = cells(t);
                    if !row
                        .iter()
                        .all(|c| c.chars().all(|ch| ch == '-' || ch == ':'))
                    {
                        table.rows.push(row);
                    }
                }
            }
        } else if let Some(table) = current.take() {
            out.push(table);
        }
    }
    out.extend(current);
    out
}

/// The message ids (`0xNN` in backticks) in `text`.
pub fn ids_in(text: &str) -> Vec<u8> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .filter_map(|t| t.strip_prefix("0x"))
        .filter_map(|h| u8::from_str_radix(h, 16).ok())
        .collect()
}

/// A field's scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    U8,
    U16,
    U32,
    U64,
    F32,
    /// Raw bytes.
    Byte,
}

impl Scalar {
    pub fn size(self) -> usize {
        match self {
            Scalar::U8 | Scalar::Byte => 1,
            Scalar::U16 => 2,
            Scalar::U32 | Scalar::F32 => 4,
            Scalar::U64 => 8,
        }
    }
}

/// How many of a field's scalars there are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Count {
    Fixed(usize),
    /// `k` (telemetry's listed models).
    K,
    /// `0…236 bytes`: whatever remains.
    Rest(usize),
}

/// A field's range, as the tables write it.
#[derive(Debug, Clone, PartialEq)]
pub enum Range {
    Any,
    Finite,
    Set(Vec<f64>),
    Between(f64, f64),
    AtLeast(f64),
    Above(f64),
    /// Anything else ("see below", "within the speed limits", …): a rule
    /// the text states.
    Rule(String),
}

impl Range {
    pub fn parse(cell: &str) -> Range {
        let c = cell.trim();
        let num = |s: &str| s.trim().replace(' ', "").parse::<f64>().ok();
        if c == "any" {
            return Range::Any;
        }
        if c == "finite" {
            return Range::Finite;
        }
        if let Some(set) = c.strip_prefix('{').and_then(|s| s.strip_suffix('}')) {
            if let Some(v) = set.split(',').map(num).collect::<Option<Vec<f64>>>() {
                return Range::Set(v);
            }
        }
        if let Some((a, b)) = c.split_once('…') {
            if let (Some(a), Some(b)) = (num(a), num(b)) {
                return Range::Between(a, b);
            }
        }
        if let Some(a) = c.strip_prefix('≥').and_then(num) {
            return Range::AtLeast(a);
        }
        if let Some(a) = c.strip_prefix('>').and_then(num) {
            return Range::Above(a);
        }
        Range::Rule(c.to_owned())
    }

    /// Whether `x` is in range (a rule holds anything: the text checks it).
    pub fn holds(&self, x: f64) -> bool {
        match self {
            Range::Any | Range::Rule(_) => true,
            Range::Finite => x.is_finite(),
            Range::Set(v) => v.contains(&x),
            Range::Between(a, b) => x.is_finite() && *a <= x && x <= *b,
            Range::AtLeast(a) => x.is_finite() && x >= *a,
            Range::Above(a) => x.is_finite() && x > *a,
        }
    }

    /// A value in range (the smallest that is), if the range says one.
    pub fn inside(&self) -> Option<f64> {
        match self {
            Range::Any | Range::Finite => Some(0.0),
            Range::Set(v) => v.first().copied(),
            Range::Between(a, _) | Range::AtLeast(a) => Some(*a),
            Range::Above(a) => Some(a + 1.0),
            Range::Rule(_) => None,
        }
    }

    /// Values just out of range, for a field of `scalar` type.
    pub fn outside(&self, scalar: Scalar) -> Vec<f64> {
        let max = match scalar {
            Scalar::U8 | Scalar::Byte => 255.0,
            Scalar::U16 => 65_535.0,
            _ => f64::INFINITY,
        };
        let mut out = match self {
            Range::Any | Range::Rule(_) => Vec::new(),
            Range::Finite => vec![f64::NAN],
            Range::Set(v) => {
                let top = v.iter().copied().fold(f64::MIN, f64::max);
                vec![top + 1.0]
            }
            Range::Between(a, b) => vec![a - 1.0, b + 1.0, b + 0.5],
            Range::AtLeast(a) => vec![a - 1.0],
            Range::Above(a) => vec![*a],
        };
        if scalar == Scalar::F32 && !matches!(self, Range::Any | Range::Rule(_)) {
            out.push(f64::NAN);
        }
        out.retain(|x| x.is_nan() || (*x >= 0.0 || scalar == Scalar::F32) && *x <= max);
        if scalar != Scalar::F32 {
            out.retain(|x| x.fract() == 0.0);
        }
        out
    }
}

/// One row of a message's field table.
#[derive(Debug, Clone)]
pub struct Field {
    /// Offset as written (`0`, `4 + 4k`).
    pub offset: String,
    pub scalar: Scalar,
    pub count: Count,
    pub name: String,
    pub range: Range,
    /// The default column, if the table has one.
    pub default: Option<String>,
}

impl Field {
    /// The offset for `k` listed models.
    pub fn offset_at(&self, k: usize) -> usize {
        let mut total = 0;
        for term in self.offset.split('+') {
            let t = term.trim();
            total += match t.strip_suffix('k') {
                Some(factor) => {
                    let f = factor.trim();
                    let f: usize = if f.is_empty() {
                        1
                    } else {
                        f.parse().expect("factor")
                    };
                    f * k
                }
                None => t.parse::<usize>().expect("offset"),
            };
        }
        total
    }

    /// Scalars in the field for `k` listed models (`rest` for a field of
    /// what remains).
    pub fn len_at(&self, k: usize, rest: usize) -> usize {
        match self.count {
            Count::Fixed(n) => n,
            Count::K => k,
            Count::Rest(_) => rest,
        }
    }
}

fn parse_type(t: &str) -> (Scalar, Count) {
    let t = t.trim();
    let scalar_of = |s: &str| match s.trim() {
        "u8" => Some(Scalar::U8),
        "u16" => Some(Scalar::U16),
        "u32" => Some(Scalar::U32),
        "u64" => Some(Scalar::U64),
        "f32" => Some(Scalar::F32),
        _ => None,
    };
    if let Some(s) = scalar_of(t) {
        return (s, Count::Fixed(1));
    }
    if let Some((n, s)) = t.split_once('×') {
        let s = scalar_of(s).expect("a scalar type after ×");
        return match n.trim() {
            "k" => (s, Count::K),
            n => (s, Count::Fixed(n.parse().expect("a count before ×"))),
        };
    }
    if let Some(n) = t.strip_suffix("bytes") {
        let n = n.trim();
        if let Some((_, hi)) = n.split_once('…') {
            return (
                Scalar::Byte,
                Count::Rest(hi.trim().parse().expect("most bytes")),
            );
        }
        return (Scalar::Byte, Count::Fixed(n.parse().expect("bytes")));
    }
    panic!("a type the tables do not use: {t:?}");
}

/// A message of the list, with its fields when it has a table.
#[derive(Debug, Clone)]
pub struct Message {
    pub id: u8,
    pub host_to_node: bool,
    pub name: String,
    /// The payload bytes as written (`29 or 49`, `43 + 4·k`).
    pub bytes: String,
    /// The ids it is answered with (host → node), in order.
    pub answers: Vec<u8>,
    pub fields: Vec<Field>,
}

/// The protocol as the document tables it.
#[derive(Debug, Clone)]
pub struct Spec {
    pub messages: BTreeMap<u8, Message>,
    /// Nack code → its meaning.
    pub codes: BTreeMap<u8, String>,
    /// The version in the frame table.
    pub frame_version: u8,
}

impl Spec {
    pub fn read(doc: &str) -> Spec {
        let tables = tables(doc);
        let list = tables
            .iter()
            .find(|t| t.heading == "Messages")
            .expect("the Messages table");
        let mut messages = BTreeMap::new();
        for row in &list.rows {
            let id = ids_in(list.cell(row, "id").expect("id"))[0];
            let answers = ids_in(list.cell(row, "answered with").unwrap_or(""));
            messages.insert(
                id,
                Message {
                    id,
                    host_to_node: list.cell(row, "direction") == Some("host → node"),
                    name: list.cell(row, "message").expect("name").to_owned(),
                    bytes: list.cell(row, "payload bytes").expect("bytes").to_owned(),
                    answers,
                    fields: Vec::new(),
                },
            );
        }
        for t in &tables {
            let ids = ids_in(&t.heading);
            if ids.len() != 1 || t.header.first().map(String::as_str) != Some("offset") {
                continue;
            }
            let Some(m) = messages.get_mut(&ids[0]) else {
                continue;
            };
            assert!(m.fields.is_empty(), "one table for {:#04x}", m.id);
            for row in &t.rows {
                let (scalar, count) = parse_type(t.cell(row, "type").expect("type"));
                m.fields.push(Field {
                    offset: t.cell(row, "offset").expect("offset").to_owned(),
                    scalar,
                    count,
                    name: t.cell(row, "field").expect("field").to_owned(),
                    range: Range::parse(t.cell(row, "range").unwrap_or("any")),
                    default: t.cell(row, "default").map(str::to_owned),
                });
            }
        }
        let codes_table = tables
            .iter()
            .find(|t| t.header.first().map(String::as_str) == Some("code"))
            .expect("the nack codes");
        let codes = codes_table
            .rows
            .iter()
            .map(|r| (r[0].parse::<u8>().expect("a code"), r[1].clone()))
            .collect();
        let frame = tables
            .iter()
            .find(|t| t.heading == "Framing")
            .expect("the frame table");
        let frame_version = frame
            .rows
            .iter()
            .find_map(|r| {
                let f = r.last()?;
                f.strip_prefix("protocol version, `u8` = ")?.parse().ok()
            })
            .expect("the frame's version");
        Spec {
            messages,
            codes,
            frame_version,
        }
    }

    /// The nack code whose meaning begins with `words`.
    pub fn code(&self, words: &str) -> u8 {
        *self
            .codes
            .iter()
            .find(|(_, m)| m.starts_with(words))
            .unwrap_or_else(|| panic!("no nack code for {words:?}"))
            .0
    }

    pub fn message(&self, id: u8) -> &Message {
        self.messages
            .get(&id)
            .unwrap_or_else(|| panic!("{id:#04x} is not in the document"))
    }
}
