//! `fingerlab report`: regenerates every table and figure of
//! `docs/RESULTS.md` from the code, or checks that the committed ones are
//! what the code gives.
//!
//! RESULTS.md is prose written by people with generated blocks in it. A
//! block runs from a line `<!-- generated: ID ... -->` to a line
//! `<!-- end: ID -->`; the report replaces what is between them and leaves
//! every other line as it is. `--check` changes nothing and fails (exit 4,
//! `report.stale`) naming each block whose text differs from what the code
//! prints, at the printed precision — a test runs it on the committed file.

mod blocks;
mod claims;
mod figures;
mod findings;
mod studies;
mod verdict;

use fingerlab_control::{ControllerConfig, Method};

use crate::cli::ReportArgs;
use crate::failure::{Failure, read_text, write_file};

pub use studies::Studies;

/// One generated block: id, the heading it gets in a new file, and its text.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// Marker id.
    pub id: &'static str,
    /// Heading for a RESULTS.md made from scratch.
    pub heading: &'static str,
    /// The text between the markers (ends with a newline).
    pub text: String,
}

fn begin_marker(id: &str) -> String {
    format!("<!-- generated: {id} (by `fingerlab report --out docs`; edit the code, not this block) -->")
}

fn end_marker(id: &str) -> String {
    format!("<!-- end: {id} -->")
}

/// The blocks of a document: (id, text between its markers), in order.
pub fn parse_blocks(doc: &str) -> Result<Vec<(String, String)>, Failure> {
    let mut out = vec![];
    let mut open: Option<(String, String)> = None;
    for (n, line) in doc.lines().enumerate() {
        if let Some(rest) = line.strip_prefix("<!-- generated: ") {
            if let Some((id, _)) = &open {
                return Err(stale_format(n, format!("a block starts inside block '{id}'")));
            }
            let id: String = rest.chars().take_while(|c| !c.is_whitespace()).collect();
            open = Some((id, String::new()));
        } else if let Some(rest) = line.strip_prefix("<!-- end: ") {
            let id = rest.trim_end_matches(" -->").trim();
            match open.take() {
                Some((open_id, text)) if open_id == id => out.push((open_id, text)),
                _ => return Err(stale_format(n, format!("an end marker for '{id}' that closes no block of that id"))),
            }
        } else if let Some((_, text)) = open.as_mut() {
            text.push_str(line);
            text.push('\n');
        }
    }
    if let Some((id, _)) = open {
        return Err(Failure::refused("report.bad_markers", format!("block '{id}' has no end marker")));
    }
    Ok(out)
}

fn stale_format(line: usize, what: String) -> Failure {
    Failure::refused("report.bad_markers", format!("RESULTS.md line {}: {what}", line + 1))
}

/// `doc` with every block's text replaced; blocks the document lacks are
/// appended under their heading. A block in the document that the code does
/// not make is an error (a renamed block would otherwise go stale silently).
pub fn splice(doc: &str, blocks: &[Block]) -> Result<String, Failure> {
    let present = parse_blocks(doc)?;
    if let Some((id, _)) = present.iter().find(|(id, _)| !blocks.iter().any(|b| b.id == id)) {
        return Err(Failure::refused(
            "report.unknown_block",
            format!("RESULTS.md has a block '{id}' the report does not make; the blocks are {}", ids(blocks)),
        ));
    }
    let mut out = String::new();
    let mut skipping = false;
    for line in doc.lines() {
        if let Some(rest) = line.strip_prefix("<!-- generated: ") {
            let id: String = rest.chars().take_while(|c| !c.is_whitespace()).collect();
            let block = blocks.iter().find(|b| b.id == id).expect("checked above");
            out.push_str(&begin_marker(&id));
            out.push('\n');
            out.push_str(&block.text);
            skipping = true;
            continue;
        }
        if line.starts_with("<!-- end: ") {
            skipping = false;
        } else if skipping {
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    for b in blocks.iter().filter(|b| !present.iter().any(|(id, _)| id == b.id)) {
        out.push_str(&format!("\n## {}\n\n{}\n{}{}\n", b.heading, begin_marker(b.id), b.text, end_marker(b.id)));
    }
    Ok(out)
}

/// The ids of blocks whose text in `doc` differs from `blocks` (or is missing).
pub fn stale(doc: &str, blocks: &[Block]) -> Result<Vec<&'static str>, Failure> {
    let present = parse_blocks(doc)?;
    Ok(blocks.iter().filter(|b| !present.iter().any(|(id, text)| id == b.id && *text == b.text)).map(|b| b.id).collect())
}

fn ids(blocks: &[Block]) -> String {
    blocks.iter().map(|b| b.id).collect::<Vec<_>>().join(", ")
}

/// A RESULTS.md with only a title, for a folder that has none.
const EMPTY: &str = "# Results on the digital twin\n";

/// Runs the command.
pub fn run(args: &ReportArgs) -> Result<(), Failure> {
    // Table 1's design, the same as every command's defaults
    let base = ControllerConfig::paper(Method::Proposed);
    let studies = Studies::compute(&base)?;
    let blocks = blocks::all(&studies);
    let path = args.out.join("RESULTS.md");
    let doc = if path.exists() { read_text(&path)? } else { EMPTY.to_string() };
    if args.check {
        let stale = stale(&doc, &blocks)?;
        if !stale.is_empty() {
            return Err(Failure::refused(
                "report.stale",
                format!(
                    "{}: the generated block(s) {} differ from what the code gives; run `fingerlab report --out {}`",
                    path.display(),
                    stale.join(", "),
                    args.out.display()
                ),
            ));
        }
        println!("{}: all {} generated blocks are what the code gives", path.display(), blocks.len());
        return Ok(());
    }
    write_file(&path, splice(&doc, &blocks)?)?;
    if !args.no_figures {
        figures::write_all(&studies, &args.out.join("figures"))?;
    }
    println!("{} blocks written to {}{}", blocks.len(), path.display(), if args.no_figures { "" } else { ", figures to figures/" });
    Ok(())
}

/// Reads nothing, writes nothing: the blocks the code gives now (for tests).
pub fn generate(base: &ControllerConfig) -> Result<Vec<Block>, Failure> {
    Ok(blocks::all(&Studies::compute(base)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(id: &'static str, text: &str) -> Block {
        Block { id, heading: "H", text: text.into() }
    }

    #[test]
    fn splice_replaces_only_between_markers_and_appends_missing_blocks() {
        let doc = format!("# T\n\nprose 1\n{}\nold\n{}\nprose 2\n", begin_marker("a"), end_marker("a"));
        let out = splice(&doc, &[block("a", "new 1\nnew 2\n"), block("b", "bee\n")]).unwrap();
        assert!(out.starts_with(&format!("# T\n\nprose 1\n{}\nnew 1\nnew 2\n{}\nprose 2\n", begin_marker("a"), end_marker("a"))), "{out}");
        assert!(out.ends_with(&format!("## H\n\n{}\nbee\n{}\n", begin_marker("b"), end_marker("b"))), "{out}");
        // splicing again changes nothing, and nothing is stale
        assert_eq!(splice(&out, &[block("a", "new 1\nnew 2\n"), block("b", "bee\n")]).unwrap(), out);
        assert!(stale(&out, &[block("a", "new 1\nnew 2\n"), block("b", "bee\n")]).unwrap().is_empty());
        // one changed digit makes its block stale
        assert_eq!(stale(&out.replace("new 2", "new 3"), &[block("a", "new 1\nnew 2\n"), block("b", "bee\n")]).unwrap(), vec!["a"]);
    }

    #[test]
    fn broken_markers_and_unknown_blocks_are_refused() {
        let unclosed = format!("{}\nx\n", begin_marker("a"));
        assert_eq!(splice(&unclosed, &[block("a", "")]).unwrap_err().code, "report.bad_markers");
        let wrong_end = format!("{}\nx\n{}\n", begin_marker("a"), end_marker("b"));
        assert_eq!(splice(&wrong_end, &[block("a", "")]).unwrap_err().code, "report.bad_markers");
        let unknown = format!("{}\nx\n{}\n", begin_marker("zzz"), end_marker("zzz"));
        assert_eq!(splice(&unknown, &[block("a", "")]).unwrap_err().code, "report.unknown_block");
    }
}
