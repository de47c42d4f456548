//! The report as one self-contained HTML page: styles inline, every figure a `data:` PNG, no
//! script or font fetched from anywhere. A short inline script marks a figure that failed to
//! decode (and counts the ones that did on `<body data-figures-rendered>`, which the browser
//! test reads).

use crate::markdown::{TIMING_BEGIN, TIMING_END};
use crate::provenance::Provenance;
use crate::timing::duration;
use crate::Report;
use base64::Engine;

/// Escapes text for HTML content and attribute values.
pub fn esc(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

const STYLE: &str = "body{font-family:sans-serif;max-width:72rem;margin:2rem auto;padding:0 1rem;line-height:1.45;color:#222}\
h1{font-size:1.6rem}h2{margin-top:2.5rem;border-bottom:1px solid #ccc}figure{margin:1.5rem 0}\
figure img{max-width:100%;border:1px solid #eee}figcaption,caption{font-size:.9rem;text-align:left;color:#333}\
table{border-collapse:collapse;margin:1rem 0;font-size:.85rem}th,td{border:1px solid #ccc;padding:.2rem .45rem;vertical-align:top}\
thead th{background:#f3f3f3}.prov{font-size:.8rem;color:#555}.missing{color:#a33}.broken{color:#a00;font-weight:bold}\
code{font-size:.85em}details{margin:.3rem 0}pre{white-space:pre-wrap;font-size:.75rem;background:#f8f8f8;padding:.4rem}";

const SCRIPT: &str = "window.addEventListener('load',function(){var n=0;document.querySelectorAll('figure img').forEach(function(i){\
if(i.complete&&i.naturalWidth>0){n++;}else{var p=document.createElement('p');p.className='broken';p.textContent='This figure failed to load.';i.after(p);}});\
document.body.setAttribute('data-figures-rendered',String(n));});";

fn made_by(p: Option<&Provenance>, name: &str) -> String {
    match p {
        Some(p) => format!(
            "<p class=\"prov\">Made by <code>{}</code>, cache key <code>{}</code>, output <code>{}</code>: <a href=\"#{}\">inputs and parameters</a>.</p>\n",
            esc(&p.instance),
            esc(p.short_key()),
            esc(&p.output_hash[..p.output_hash.len().min(12)]),
            p.anchor()
        ),
        None => format!("<p class=\"prov\">Made by <code>{}</code> (no record).</p>\n", esc(name)),
    }
}

/// Renders the whole report.
pub fn render(r: &Report) -> String {
    let s = r.study;
    let b64 = base64::engine::general_purpose::STANDARD;
    let mut h = String::from("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h += &format!("<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{}</h1>\n", esc(&r.title()), esc(&r.title()));
    h += &format!(
        "<p>The study of the FlyGM paper, rebuilt end to end by flypipe: profile <code>{}</code>, built at commit <code>{}</code>. Every figure and table names the stage instance that made it; <a href=\"#provenance\">Provenance</a> lists each instance's cache key, parameters and input hashes. <a href=\"#what-differs\">What differs from the paper</a> is generated from this run's configuration.</p>\n",
        esc(&s.profile),
        esc(&s.build.commit_text())
    );
    h += "<nav><ol>\n";
    for sec in &r.sections {
        h += &format!("<li><a href=\"#{}\">{}</a></li>\n", sec.spec.id, esc(sec.spec.title));
    }
    if !s.experiments.is_empty() {
        h += "<li><a href=\"#experiments\">Named experiments</a></li>\n";
    }
    h += "<li><a href=\"#what-differs\">What differs from the paper</a></li>\n<li><a href=\"#run-time\">Run time</a></li>\n<li><a href=\"#provenance\">Provenance</a></li>\n</ol></nav>\n";
    for sec in &r.sections {
        h += &format!("<section id=\"{}\">\n<h2>{}</h2>\n<p><em>Paper: {}.</em> {}</p>\n", sec.spec.id, esc(sec.spec.title), esc(sec.spec.paper), esc(sec.spec.what));
        if !sec.facts.is_empty() {
            h += &format!("<ul>{}</ul>\n", sec.facts.iter().map(|f| format!("<li>{}</li>", esc(f))).collect::<String>());
        }
        for f in &sec.figures {
            h += &format!(
                "<figure id=\"fig-{}\">\n<img alt=\"{}\" src=\"data:image/png;base64,{}\">\n<figcaption><strong>{}.</strong> {}</figcaption>\n{}</figure>\n",
                esc(&f.stem),
                esc(&f.what),
                b64.encode(&f.png),
                esc(&f.stem),
                esc(&f.what),
                made_by(s.instance(&f.made_by), &f.made_by)
            );
        }
        for t in &sec.tables {
            h += &t.table.html();
            h += &made_by(s.instance(&t.made_by), &t.made_by);
        }
        if !sec.missing.is_empty() {
            h += &format!("<p class=\"missing\">Not produced by this run: {}.</p>\n", esc(&sec.missing.join(", ")));
        }
        h += "</section>\n";
    }
    if !s.experiments.is_empty() {
        h += "<section id=\"experiments\">\n<h2>Named experiments</h2>\n<p>Each experiment is an overlay on a profile, declared in <code>experiments/NAME.yaml</code> and run by name; its results below are its last run's, as the cache holds them.</p>\n";
        for e in &s.experiments {
            h += &format!("<h3 id=\"{}\"><code>{}</code>: {}</h3>\n", e.anchor(), esc(&e.def.name), esc(&e.def.question));
            h += &format!(
                "<p>Profile <code>{}</code>, file <code>{}</code>{}. {}</p>\n",
                esc(&e.def.profile),
                esc(&e.def.file),
                e.def.finding.as_ref().map(|f| format!(", written up in <code>{}</code>", esc(f))).unwrap_or_default(),
                esc(&e.status())
            );
            if !e.def.overrides.is_empty() {
                h += &format!("<p>Overrides: {}.</p>\n", e.def.overrides.iter().map(|o| format!("<code>{}</code>", esc(o))).collect::<Vec<_>>().join(", "));
            }
            let rows = e.rows();
            if !rows.is_empty() {
                h += &format!("<table><thead><tr><th>Instance</th><th>Key</th>{}</tr></thead><tbody>\n", e.columns().iter().map(|c| format!("<th>{}</th>", esc(c))).collect::<String>());
                for r in rows {
                    h += &format!("<tr>{}</tr>\n", r.iter().map(|c| format!("<td>{}</td>", esc(c))).collect::<String>());
                }
                h += "</tbody></table>\n";
            }
        }
        h += "</section>\n";
    }
    h += "<section id=\"what-differs\">\n<h2>What differs from the paper</h2>\n<table><thead><tr><th>Aspect</th><th>Paper</th><th>This run</th><th>Same</th></tr></thead><tbody>\n";
    for d in &r.differences {
        h += &format!("<tr><th>{}</th><td>{}</td><td>{}</td><td>{}</td></tr>\n", esc(&d.aspect), esc(&d.paper), esc(&d.ours), if d.same { "yes" } else { "no" });
    }
    h += "</tbody></table>\n</section>\n";
    h += &format!("<section id=\"run-time\">\n<h2>Run time</h2>\n{TIMING_BEGIN}\n<table><thead><tr><th>Stage</th><th>Instances</th><th>Wall time, sum</th><th>Longest</th><th>CPU time</th></tr></thead><tbody>\n");
    for t in &r.timing.stages {
        h += &format!("<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n", esc(&t.stage), t.instances, duration(t.total_s), duration(t.max_s), duration(t.cpu_s));
    }
    h += &format!("</tbody></table>\n<p>{}</p>\n", esc(&r.timing.summary()));
    h += &format!("{TIMING_END}\n</section>\n");
    h += &format!(
        "<section id=\"provenance\">\n<h2>Provenance</h2>\n<p>Built at commit <code>{}</code>. Libraries: {}.</p>\n",
        esc(&s.build.commit_text()),
        esc(&s.build.crates.iter().map(|(n, v)| format!("{n} {v}")).collect::<Vec<_>>().join(", "))
    );
    if let Some(p) = s.instances.first() {
        h += &format!("<p>Environment: {}.</p>\n", esc(&p.record.env.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ")));
    }
    h += "<table><thead><tr><th>Instance</th><th>Cache key</th><th>Output hash</th><th>Code identity</th><th>Inputs and parameters</th></tr></thead><tbody>\n";
    for p in &s.instances {
        let inputs: String = p.record.inputs.iter().map(|(n, hash)| format!("{}: {}\n", n, hash)).collect();
        let params = serde_json::to_string_pretty(&p.record.params).unwrap_or_default();
        h += &format!(
            "<tr id=\"{}\"><td><code>{}</code></td><td><code>{}</code></td><td><code>{}</code></td><td><code>{}</code></td><td><details><summary>{} inputs, {} parameters</summary><pre>{}</pre><pre>{}</pre></details></td></tr>\n",
            p.anchor(),
            esc(&p.instance),
            esc(p.short_key()),
            esc(&p.output_hash[..p.output_hash.len().min(12)]),
            esc(&p.record.code.hash[..p.record.code.hash.len().min(12)]),
            p.record.inputs.len(),
            p.record.params.len(),
            esc(&inputs),
            esc(&params)
        );
    }
    h += "</tbody></table>\n</section>\n";
    h += &format!("<script>{SCRIPT}</script>\n</body>\n</html>\n");
    h
}
