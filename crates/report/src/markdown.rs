//! The report as Markdown: `report.md`, with each figure as `figures/STEM.png` beside it.

use crate::provenance::Provenance;
use crate::timing::duration;
use crate::Report;

/// The line before the run's timings (the only block that differs between runs with the same
/// results).
pub const TIMING_BEGIN: &str = "<!-- timing: begin -->";
/// The line after them.
pub const TIMING_END: &str = "<!-- timing: end -->";

/// `text` with everything between [`TIMING_BEGIN`] and [`TIMING_END`] removed (both renderings
/// use the markers), to compare two reports of the same results.
pub fn without_timing(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(a) = rest.find(TIMING_BEGIN) {
        out.push_str(&rest[..a]);
        match rest[a..].find(TIMING_END) {
            Some(b) => rest = &rest[a + b + TIMING_END.len()..],
            None => return out,
        }
    }
    out.push_str(rest);
    out
}

fn cell(t: &str) -> String {
    t.replace('|', "\\|").replace('\n', " ")
}

/// One line naming the instance that made a figure or table and its key.
pub fn made_by(p: Option<&Provenance>, name: &str) -> String {
    match p {
        Some(p) => format!("made by `{}` (key `{}`, output `{}`); its inputs and parameters: [provenance](#{})", p.instance, p.short_key(), &p.output_hash[..p.output_hash.len().min(12)], p.anchor()),
        None => format!("made by `{name}` (no record)"),
    }
}

/// Renders the whole report.
pub fn render(r: &Report) -> String {
    let s = r.study;
    let mut md = format!("# {}\n\n", r.title());
    md += &format!(
        "The study of the FlyGM paper, rebuilt end to end by flypipe: profile `{}`, built at commit `{}`. Every figure and table below names the stage instance that made it; the [provenance](#provenance) section lists each instance's cache key, parameters and input hashes. The section [what differs from the paper](#what-differs-from-the-paper) is generated from this run's configuration.\n\n",
        s.profile,
        s.build.commit_text()
    );
    for sec in &r.sections {
        md += &format!("## {}\n\n*Paper: {}.* {}\n\n", sec.spec.title, sec.spec.paper, sec.spec.what);
        for f in &sec.facts {
            md += &format!("- {f}\n");
        }
        if !sec.facts.is_empty() {
            md += "\n";
        }
        for f in &sec.figures {
            md += &format!("![{}](figures/{}.png)\n\n**{}.** {} — {}.\n\n", cell(&f.what), f.stem, f.stem, f.what, made_by(s.instance(&f.made_by), &f.made_by));
        }
        for t in &sec.tables {
            md += &t.table.markdown();
            md += &format!("\n{}.\n\n", made_by(s.instance(&t.made_by), &t.made_by));
        }
        if !sec.missing.is_empty() {
            md += &format!("Not produced by this run: {}.\n\n", sec.missing.join(", "));
        }
    }
    if !s.experiments.is_empty() {
        md += "## Named experiments\n\nEach experiment is an overlay on a profile, declared in `experiments/NAME.yaml` and run by name; its results below are its last run's, as the cache holds them.\n\n";
        for e in &s.experiments {
            md += &format!("<a id=\"{}\"></a>\n### `{}`: {}\n\n", e.anchor(), e.def.name, e.def.question);
            md += &format!("Profile `{}`, file `{}`{}. {}\n\n", e.def.profile, e.def.file, e.def.finding.as_ref().map(|f| format!(", written up in `{f}`")).unwrap_or_default(), e.status());
            if !e.def.overrides.is_empty() {
                md += &format!("Overrides: {}.\n\n", e.def.overrides.iter().map(|o| format!("`{o}`")).collect::<Vec<_>>().join(", "));
            }
            let rows = e.rows();
            if !rows.is_empty() {
                let cols = e.columns();
                md += &format!("| Instance | Key | {} |\n|{}\n", cols.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | "), " --- |".repeat(cols.len() + 2));
                for r in rows {
                    md += &format!("| {} |\n", r.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | "));
                }
                md += "\n";
            }
        }
    }
    md += "## What differs from the paper\n\n| Aspect | Paper | This run | Same |\n| --- | --- | --- | --- |\n";
    for d in &r.differences {
        md += &format!("| {} | {} | {} | {} |\n", cell(&d.aspect), cell(&d.paper), cell(&d.ours), if d.same { "yes" } else { "no" });
    }
    md += "\n## Run time\n\n";
    md += &format!("{TIMING_BEGIN}\n");
    md += "| Stage | Instances | Wall time, sum | Longest | CPU time |\n| --- | --- | --- | --- | --- |\n";
    for t in &r.timing.stages {
        md += &format!("| {} | {} | {} | {} | {} |\n", t.stage, t.instances, duration(t.total_s), duration(t.max_s), duration(t.cpu_s));
    }
    md += &format!("\n{}\n", r.timing.summary());
    md += &format!("{TIMING_END}\n\n");
    md += "## Provenance\n\n";
    md += &format!("Built at commit `{}`. Libraries: {}.\n\n", s.build.commit_text(), s.build.crates.iter().map(|(n, v)| format!("{n} {v}")).collect::<Vec<_>>().join(", "));
    if let Some(p) = s.instances.first() {
        md += &format!("Environment: {}.\n\n", p.record.env.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", "));
    }
    for p in &s.instances {
        md += &format!("<a id=\"{}\"></a>\n### `{}`\n\n", p.anchor(), p.instance);
        md += &format!("- stage `{}`, cache key `{}`\n- output hash `{}`\n- code identity `{}`\n", p.record.stage, p.key, p.output_hash, p.record.code.hash);
        for (name, hash) in &p.record.inputs {
            md += &format!("- input `{name}`: `{hash}`\n");
        }
        md += &format!("- parameters: `{}`\n\n", serde_json::to_string(&p.record.params).unwrap_or_default());
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_blocks_are_cut_out() {
        let t = format!("a\n{TIMING_BEGIN}\n1 s\n{TIMING_END}\nb {TIMING_BEGIN} 2 s {TIMING_END} c");
        assert_eq!(without_timing(&t), "a\n\nb  c");
        assert_eq!(without_timing("plain"), "plain");
    }
}
