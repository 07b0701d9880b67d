//! Generates the message layouts (`$OUT_DIR/messages.rs`) and the enum values cbefore reads
//! (`$OUT_DIR/enums.rs`, from `xml/enums.xml`) from MAVLink XML:
//! `xml/minimal-common.xml` and `xml/ardupilotmega.xml` (verbatim copies of the upstream
//! definitions cbefore reads) and the project's dialect `python/cbefore/dialects/cbefore.xml`
//! (ESC_STATUS, #291), whose `<include>` is not followed (the included messages cbefore needs are
//! in the vendored files).
//!
//! The rules are mavgen's (pymavlink/generator/mavparse.py): fields before `<extensions/>` are
//! sent sorted by element size, largest first (stable), then the extensions in declared order;
//! CRC_EXTRA is the X.25 CRC of `"NAME "` and, per sorted base field, `"type name "` plus the
//! array length byte for arrays, folded to one byte (`lo ^ hi`). `uint8_t_mavlink_version` is
//! a `uint8_t`. The build fails on anything it cannot represent.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // build script

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

// the crate's own CRC, so CRC_EXTRA is computed by the code that checks frames
#[path = "src/crc.rs"]
#[allow(dead_code)] // the build script needs only the accumulator
mod crc;
use crc::{x25_accumulate as x25, X25_INIT};

const XML_FILES: [&str; 3] = [
    "xml/minimal-common.xml",
    "xml/ardupilotmega.xml",
    "../../python/cbefore/dialects/cbefore.xml",
];

/// Header columns every table has; a message field of the same name would collide.
const HEADER_COLUMNS: [&str; 7] = [
    "time_us", "frame", "sysid", "compid", "seq", "protocol", "signed",
];

struct Field {
    name: String,
    /// MAVLink type without array suffix, as it enters CRC_EXTRA (`uint8_t`, `float`...).
    mav_type: String,
    rust: &'static str,
    variant: &'static str,
    size: usize,
    array: usize, // 1 for scalars
    extension: bool,
    offset: usize,
}

struct Message {
    id: u32,
    name: String,
    fields: Vec<Field>, // wire order
    crc_extra: u8,
    min_len: usize,
    len: usize,
    source: String,
}

fn scalar(t: &str) -> Option<(&'static str, &'static str, usize)> {
    Some(match t {
        "uint8_t" | "uint8_t_mavlink_version" | "char" => ("u8", "U8", 1),
        "int8_t" => ("i8", "I8", 1),
        "uint16_t" => ("u16", "U16", 2),
        "int16_t" => ("i16", "I16", 2),
        "uint32_t" => ("u32", "U32", 4),
        "int32_t" => ("i32", "I32", 4),
        "uint64_t" => ("u64", "U64", 8),
        "int64_t" => ("i64", "I64", 8),
        "float" => ("f32", "F32", 4),
        "double" => ("f64", "F64", 8),
        _ => return None,
    })
}

fn parse_file(path: &Path, out: &mut Vec<Message>) {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{} is not valid XML: {e}", path.display()));
    for m in doc.descendants().filter(|n| n.has_tag_name("message")) {
        let name = m
            .attribute("name")
            .expect("message without name")
            .to_string();
        let id: u32 = m
            .attribute("id")
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{name}: bad id"));
        let mut fields = Vec::new();
        let mut extension = false;
        for c in m.children().filter(|c| c.is_element()) {
            if c.has_tag_name("extensions") {
                extension = true;
            } else if c.has_tag_name("field") {
                let fname = c.attribute("name").expect("field without name").to_string();
                let ty = c.attribute("type").expect("field without type");
                let (base, array) = match ty.split_once('[') {
                    Some((b, n)) => (b, n.trim_end_matches(']').parse::<usize>().unwrap()),
                    None => (ty, 1),
                };
                let (rust, variant, size) =
                    scalar(base).unwrap_or_else(|| panic!("{name}.{fname}: unsupported type {ty}"));
                assert!(
                    (1..=255).contains(&array),
                    "{name}.{fname}: array length {array}"
                );
                assert!(
                    !HEADER_COLUMNS.contains(&fname.as_str()),
                    "{name}.{fname} collides with a header column"
                );
                let mav_type = if base == "uint8_t_mavlink_version" {
                    "uint8_t"
                } else {
                    base
                };
                fields.push(Field {
                    name: fname,
                    mav_type: mav_type.to_string(),
                    rust,
                    variant,
                    size,
                    array,
                    extension,
                    offset: 0,
                });
            }
        }
        // wire order: base fields by element size (stable, largest first), then extensions
        let (mut base, ext): (Vec<Field>, Vec<Field>) =
            fields.into_iter().partition(|f| !f.extension);
        base.sort_by_key(|f| std::cmp::Reverse(f.size));
        let mut crc = x25(X25_INIT, format!("{name} ").as_bytes());
        for f in &base {
            crc = x25(crc, format!("{} {} ", f.mav_type, f.name).as_bytes());
            if f.array > 1 {
                crc = x25(crc, &[f.array as u8]);
            }
        }
        let crc_extra = ((crc & 0xff) ^ (crc >> 8)) as u8;
        let mut fields: Vec<Field> = base.into_iter().chain(ext).collect();
        let mut off = 0;
        let mut min_len = 0;
        for f in &mut fields {
            f.offset = off;
            off += f.size * f.array;
            if !f.extension {
                min_len = off;
            }
        }
        assert!(off <= 255, "{name}: payload of {off} bytes");
        assert!(
            !out.iter().any(|o| o.id == id),
            "message id {id} defined twice"
        );
        out.push(Message {
            id,
            name,
            fields,
            crc_extra,
            min_len,
            len: off,
            source: path.file_name().unwrap().to_string_lossy().into_owned(),
        });
    }
}

fn camel(name: &str) -> String {
    name.split('_')
        .map(|w| {
            let mut c = w.chars();
            match c.next() {
                Some(f) => f.to_ascii_uppercase().to_string() + &c.as_str().to_ascii_lowercase(),
                None => String::new(),
            }
        })
        .collect()
}

fn ident(name: &str) -> String {
    const KEYWORDS: [&str; 12] = [
        "type", "match", "ref", "mod", "move", "loop", "fn", "impl", "use", "where", "box", "yield",
    ];
    if KEYWORDS.contains(&name) {
        format!("r#{name}")
    } else {
        name.to_string()
    }
}

fn generate(msgs: &[Message]) -> String {
    let mut s = String::new();
    let w = &mut s;
    writeln!(
        w,
        "// Generated by build.rs from the MAVLink XML; do not edit."
    )
    .unwrap();
    for m in msgs {
        let ty = camel(&m.name);
        writeln!(
            w,
            "/// `{}` (#{}, from {}): fields in wire order; CRC_EXTRA {}, payload {} bytes ({} without extensions).",
            m.name, m.id, m.source, m.crc_extra, m.len, m.min_len
        )
        .unwrap();
        writeln!(
            w,
            "#[derive(Debug, Clone, Copy, PartialEq, Default)]\npub struct {ty} {{"
        )
        .unwrap();
        for f in &m.fields {
            let t = if f.array > 1 {
                format!("[{}; {}]", f.rust, f.array)
            } else {
                f.rust.to_string()
            };
            writeln!(
                w,
                "    /// `{}` ({}{}).",
                f.name,
                f.mav_type,
                if f.array > 1 {
                    format!("[{}]", f.array)
                } else {
                    String::new()
                }
            )
            .unwrap();
            writeln!(w, "    pub {}: {t},", ident(&f.name)).unwrap();
        }
        writeln!(w, "}}\n").unwrap();
        writeln!(w, "impl {ty} {{").unwrap();
        writeln!(w, "    /// Message id.\n    pub const ID: u32 = {};", m.id).unwrap();
        writeln!(
            w,
            "    /// Message name.\n    pub const NAME: &'static str = \"{}\";",
            m.name
        )
        .unwrap();
        writeln!(
            w,
            "    /// CRC_EXTRA seed.\n    pub const CRC_EXTRA: u8 = {};",
            m.crc_extra
        )
        .unwrap();
        writeln!(
            w,
            "    /// Full payload length (with extensions).\n    pub const LEN: usize = {};",
            m.len
        )
        .unwrap();
        writeln!(
            w,
            "    /// Decodes a full-length payload (little endian, wire order)."
        )
        .unwrap();
        writeln!(
            w,
            "    pub fn from_payload(p: &[u8; {}]) -> Self {{\n        Self {{",
            m.len
        )
        .unwrap();
        for f in &m.fields {
            if f.array > 1 {
                writeln!(
                    w,
                    "            {}: core::array::from_fn(|i| {}::from_le_bytes(take(p, {} + i * {}))),",
                    ident(&f.name), f.rust, f.offset, f.size
                )
                .unwrap();
            } else {
                writeln!(
                    w,
                    "            {}: {}::from_le_bytes(take(p, {})),",
                    ident(&f.name),
                    f.rust,
                    f.offset
                )
                .unwrap();
            }
        }
        writeln!(w, "        }}\n    }}").unwrap();
        writeln!(
            w,
            "    /// Encodes the full-length payload (the inverse of `from_payload`)."
        )
        .unwrap();
        writeln!(
            w,
            "    pub fn to_payload(&self) -> [u8; {}] {{\n        let mut p = [0u8; {}];",
            m.len, m.len
        )
        .unwrap();
        for f in &m.fields {
            if f.array > 1 {
                writeln!(
                    w,
                    "        for (i, v) in self.{}.iter().enumerate() {{\n            put(&mut p, {} + i * {}, &v.to_le_bytes());\n        }}",
                    ident(&f.name), f.offset, f.size
                )
                .unwrap();
            } else {
                writeln!(
                    w,
                    "        put(&mut p, {}, &self.{}.to_le_bytes());",
                    f.offset,
                    ident(&f.name)
                )
                .unwrap();
            }
        }
        writeln!(w, "        p\n    }}\n}}\n").unwrap();
        // columns
        writeln!(
            w,
            "/// Columns of decoded `{}` messages (arrays flattened row-major).",
            m.name
        )
        .unwrap();
        writeln!(
            w,
            "#[derive(Debug, Clone, PartialEq, Default)]\npub struct {ty}Columns {{"
        )
        .unwrap();
        for f in &m.fields {
            writeln!(
                w,
                "    /// `{}`{}.",
                f.name,
                if f.array > 1 {
                    format!(", {} per row", f.array)
                } else {
                    String::new()
                }
            )
            .unwrap();
            writeln!(w, "    pub {}: Vec<{}>,", ident(&f.name), f.rust).unwrap();
        }
        writeln!(w, "}}\n").unwrap();
        writeln!(w, "impl {ty}Columns {{").unwrap();
        writeln!(
            w,
            "    /// Appends one message.\n    pub fn push(&mut self, m: &{ty}) {{"
        )
        .unwrap();
        for f in &m.fields {
            if f.array > 1 {
                writeln!(
                    w,
                    "        self.{0}.extend_from_slice(&m.{0});",
                    ident(&f.name)
                )
                .unwrap();
            } else {
                writeln!(w, "        self.{0}.push(m.{0});", ident(&f.name)).unwrap();
            }
        }
        writeln!(w, "    }}").unwrap();
        writeln!(w, "    /// The message of row `i`, if any.\n    pub fn row(&self, i: usize) -> Option<{ty}> {{").unwrap();
        let f0 = &m.fields[0];
        writeln!(
            w,
            "        if i * {} >= self.{}.len() {{\n            return None;\n        }}",
            f0.array,
            ident(&f0.name)
        )
        .unwrap();
        writeln!(w, "        Some({ty} {{").unwrap();
        for f in &m.fields {
            if f.array > 1 {
                writeln!(
                    w,
                    "            {0}: core::array::from_fn(|k| self.{0}[i * {1} + k]),",
                    ident(&f.name),
                    f.array
                )
                .unwrap();
            } else {
                writeln!(w, "            {0}: self.{0}[i],", ident(&f.name)).unwrap();
            }
        }
        writeln!(w, "        }})\n    }}").unwrap();
        writeln!(w, "    /// Every column with its field name.\n    pub fn columns(&self) -> Vec<(&'static str, Column<'_>)> {{\n        vec![").unwrap();
        for f in &m.fields {
            writeln!(
                w,
                "            (\"{}\", Column {{ data: ColumnData::{}(&self.{}), width: {} }}),",
                f.name,
                f.variant,
                ident(&f.name),
                f.array
            )
            .unwrap();
        }
        writeln!(w, "        ]\n    }}\n}}\n").unwrap();
    }
    // enums and dispatch
    writeln!(w, "/// A decoded message of one of the generated types.\n#[derive(Debug, Clone, Copy, PartialEq)]\npub enum Message {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "    /// `{}`.\n    {}({}),",
            m.name,
            camel(&m.name),
            camel(&m.name)
        )
        .unwrap();
    }
    writeln!(w, "}}\n").unwrap();
    writeln!(w, "/// The generated message types.\n#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]\npub enum MessageKind {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "    /// `{}` (#{}).\n    {},",
            m.name,
            m.id,
            camel(&m.name)
        )
        .unwrap();
    }
    writeln!(w, "}}\n").unwrap();
    writeln!(w, "impl MessageKind {{\n    /// Every kind, in id order.\n    pub const ALL: [MessageKind; {}] = [", msgs.len()).unwrap();
    for m in msgs {
        writeln!(w, "        MessageKind::{},", camel(&m.name)).unwrap();
    }
    writeln!(w, "    ];").unwrap();
    writeln!(w, "    /// The kind of message id `id`, if generated.\n    pub fn from_id(id: u32) -> Option<Self> {{\n        match id {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "            {} => Some(MessageKind::{}),",
            m.id,
            camel(&m.name)
        )
        .unwrap();
    }
    writeln!(w, "            _ => None,\n        }}\n    }}").unwrap();
    writeln!(w, "    /// The kind named `name` (MAVLink upper-case name).\n    pub fn from_name(name: &str) -> Option<Self> {{\n        match name {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "            \"{}\" => Some(MessageKind::{}),",
            m.name,
            camel(&m.name)
        )
        .unwrap();
    }
    writeln!(w, "            _ => None,\n        }}\n    }}").unwrap();
    writeln!(w, "    /// Static facts of the message (layout, CRC_EXTRA).\n    pub fn info(self) -> &'static MessageInfo {{\n        match self {{").unwrap();
    for (i, m) in msgs.iter().enumerate() {
        writeln!(
            w,
            "            MessageKind::{} => &MESSAGE_INFO[{i}],",
            camel(&m.name)
        )
        .unwrap();
    }
    writeln!(w, "        }}\n    }}").unwrap();
    writeln!(w, "    /// Decodes a payload of any length: shorter ones (MAVLink 2 trims trailing zeros) are\n    /// zero-extended, longer ones cut to the known fields.\n    pub fn decode(self, payload: &[u8]) -> Message {{\n        match self {{").unwrap();
    for m in msgs {
        let ty = camel(&m.name);
        writeln!(
            w,
            "            MessageKind::{ty} => Message::{ty}({ty}::from_payload(&padded(payload))),"
        )
        .unwrap();
    }
    writeln!(w, "        }}\n    }}\n}}\n").unwrap();
    writeln!(w, "impl Message {{\n    /// Its kind.\n    pub fn kind(&self) -> MessageKind {{\n        match self {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "            Message::{0}(_) => MessageKind::{0},",
            camel(&m.name)
        )
        .unwrap();
    }
    writeln!(w, "        }}\n    }}").unwrap();
    writeln!(w, "    /// The full-length payload.\n    pub fn to_payload(&self) -> Vec<u8> {{\n        match self {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "            Message::{0}(m) => m.to_payload().to_vec(),",
            camel(&m.name)
        )
        .unwrap();
    }
    writeln!(w, "        }}\n    }}\n}}\n").unwrap();
    // tables
    writeln!(w, "/// One column table per generated message type.\n#[derive(Debug, Clone, PartialEq, Default)]\npub struct Tables {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "    /// `{}` rows.\n    pub {}: Table<{}Columns>,",
            m.name,
            m.name.to_ascii_lowercase(),
            camel(&m.name)
        )
        .unwrap();
    }
    writeln!(w, "}}\n").unwrap();
    writeln!(w, "impl Tables {{\n    /// Appends a message with its header; returns its row.\n    pub fn push(&mut self, header: &Header, m: &Message) -> usize {{\n        match m {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "            Message::{}(x) => self.{}.push(header, |c| c.push(x)),",
            camel(&m.name),
            m.name.to_ascii_lowercase()
        )
        .unwrap();
    }
    writeln!(w, "        }}\n    }}").unwrap();
    writeln!(w, "    /// Header and field columns of one kind.\n    pub fn columns(&self, kind: MessageKind) -> (&HeaderColumns, Vec<(&'static str, Column<'_>)>) {{\n        match kind {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "            MessageKind::{} => (&self.{1}.header, self.{1}.fields.columns()),",
            camel(&m.name),
            m.name.to_ascii_lowercase()
        )
        .unwrap();
    }
    writeln!(w, "        }}\n    }}").unwrap();
    writeln!(w, "    /// The message in row `row` of one kind's table, if any.\n    pub fn message(&self, kind: MessageKind, row: usize) -> Option<Message> {{\n        match kind {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "            MessageKind::{0} => self.{1}.fields.row(row).map(Message::{0}),",
            camel(&m.name),
            m.name.to_ascii_lowercase()
        )
        .unwrap();
    }
    writeln!(w, "        }}\n    }}").unwrap();
    writeln!(w, "    /// The header of row `row` of one kind's table, if any.\n    pub fn header(&self, kind: MessageKind, row: usize) -> Option<Header> {{\n        match kind {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "            MessageKind::{} => self.{}.header.row(row),",
            camel(&m.name),
            m.name.to_ascii_lowercase()
        )
        .unwrap();
    }
    writeln!(w, "        }}\n    }}").unwrap();
    writeln!(w, "    /// Rows of one kind.\n    pub fn len(&self, kind: MessageKind) -> usize {{\n        match kind {{").unwrap();
    for m in msgs {
        writeln!(
            w,
            "            MessageKind::{} => self.{}.header.len(),",
            camel(&m.name),
            m.name.to_ascii_lowercase()
        )
        .unwrap();
    }
    writeln!(w, "        }}\n    }}\n}}\n").unwrap();
    // info table
    writeln!(w, "/// Static facts of every generated message, in id order.\npub const MESSAGE_INFO: [MessageInfo; {}] = [", msgs.len()).unwrap();
    for m in msgs {
        writeln!(
            w,
            "    MessageInfo {{ id: {}, name: \"{}\", crc_extra: {}, min_len: {}, len: {}, fields: &[",
            m.id, m.name, m.crc_extra, m.min_len, m.len
        )
        .unwrap();
        for f in &m.fields {
            writeln!(
                w,
                "        FieldInfo {{ name: \"{}\", mav_type: \"{}\", array: {}, offset: {}, extension: {} }},",
                f.name, f.mav_type, f.array, f.offset, f.extension
            )
            .unwrap();
        }
        writeln!(w, "    ] }},").unwrap();
    }
    writeln!(w, "];").unwrap();
    s
}

/// `(enum, [(entry, value)])` of every `<enum>` in `path`, in file order.
fn parse_enums(path: &Path) -> Vec<(String, Vec<(String, u32)>)> {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{} is not valid XML: {e}", path.display()));
    let mut out: Vec<(String, Vec<(String, u32)>)> = Vec::new();
    for e in doc.descendants().filter(|n| n.has_tag_name("enum")) {
        let name = e.attribute("name").expect("enum without name").to_string();
        assert!(!out.iter().any(|(n, _)| *n == name), "enum {name} twice");
        let entries: Vec<(String, u32)> = e
            .children()
            .filter(|c| c.has_tag_name("entry"))
            .map(|c| {
                let entry = c.attribute("name").expect("entry without name").to_string();
                let value = c
                    .attribute("value")
                    .and_then(|v| v.parse().ok())
                    .unwrap_or_else(|| panic!("{entry}: entry without a decimal value"));
                (entry, value)
            })
            .collect();
        out.push((name, entries));
    }
    out
}

fn generate_enums(enums: &[(String, Vec<(String, u32)>)]) -> String {
    let mut s = String::from("// Generated by build.rs from xml/enums.xml; do not edit.\n");
    s.push_str(
        "/// `(enum, [(entry, value)])`: every vendored MAVLink enum, entries in XML order.\n",
    );
    s.push_str("pub const ENUMS: &[(&str, &[(&str, u32)])] = &[\n");
    for (name, entries) in enums {
        writeln!(s, "    (\"{name}\", &[").unwrap();
        for (entry, value) in entries {
            writeln!(s, "        (\"{entry}\", {value}),").unwrap();
        }
        s.push_str("    ]),\n");
    }
    s.push_str("];\n");
    s
}

fn main() {
    let dir = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let enums_xml = dir.join("xml/enums.xml");
    println!("cargo:rerun-if-changed={}", enums_xml.display());
    let enums = generate_enums(&parse_enums(&enums_xml));
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    std::fs::write(out_dir.join("enums.rs"), enums).unwrap();
    let mut msgs = Vec::new();
    for f in XML_FILES {
        let p = dir.join(f);
        println!("cargo:rerun-if-changed={}", p.display());
        parse_file(&p, &mut msgs);
    }
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=src/crc.rs");
    msgs.sort_by_key(|m| m.id);
    assert!(msgs.len() <= 64, "KindSet is a 64-bit mask");
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("messages.rs");
    std::fs::write(&out, generate(&msgs)).unwrap();
}
