//! A table as the paper prints them (row groups of a label and several metric rows, a column per
//! condition, mean ± std, the best per column in bold), written as Markdown and as LaTeX
//! (booktabs, like the paper's source) and as an HTML fragment (for the report).

use serde::{Deserialize, Serialize};

/// A number with its spread over seeds (`std` absent for a single seed).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Value {
    /// The mean over seeds.
    pub mean: f64,
    /// The sample std over seeds.
    pub std: Option<f64>,
}

impl Value {
    /// Mean and sample std (n - 1) of `xs`; no std for fewer than two values.
    pub fn over(xs: &[f64]) -> Option<Value> {
        if xs.is_empty() {
            return None;
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let std = (xs.len() > 1).then(|| (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
        Some(Value { mean, std })
    }
}

/// Which direction is better, for the bold mark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Better {
    /// Lower is better (↓).
    Lower,
    /// Higher is better (↑).
    Higher,
    /// Not compared (no bold).
    Neither,
}

/// One metric row of a group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricRow {
    /// E.g. "Angle err (deg) ↓".
    pub metric: String,
    /// One cell per column (`None`: not run).
    pub cells: Vec<Option<Value>>,
    /// Rows sharing a `compare` tag compete for the bold mark per column (e.g. every model's
    /// horizon angle error; the paper's numbers among themselves).
    pub compare: Option<String>,
    /// Which direction of this row is better.
    pub better: Better,
    /// Decimal places.
    pub digits: usize,
}

/// A labelled group of metric rows (one model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// The group's label (the model).
    pub label: String,
    /// Its metric rows.
    pub rows: Vec<MetricRow>,
}

/// A whole table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// File stem (`table1_topologies`).
    pub name: String,
    /// Column headers after "Model" and "Metric".
    pub columns: Vec<String>,
    /// Per column, which direction is better (overrides the rows'; empty: the rows decide).
    pub column_better: Vec<Better>,
    /// The row groups, in print order.
    pub groups: Vec<Group>,
    /// The caption: what, under which conditions, from which data.
    pub caption: String,
}

impl Table {
    /// `(group, row, column)` of every bold cell: per column and `compare` tag, the best mean.
    fn bold(&self) -> Vec<(usize, usize, usize)> {
        let mut out = Vec::new();
        let mut tags: Vec<&str> = self.groups.iter().flat_map(|g| g.rows.iter().filter_map(|r| r.compare.as_deref())).collect();
        tags.sort_unstable();
        tags.dedup();
        for tag in tags {
            for c in 0..self.columns.len() {
                let mut best: Option<(f64, Vec<(usize, usize)>)> = None;
                let mut candidates = 0usize;
                for (gi, g) in self.groups.iter().enumerate() {
                    for (ri, r) in g.rows.iter().enumerate() {
                        let better = self.column_better.get(c).copied().unwrap_or(r.better);
                        if r.compare.as_deref() != Some(tag) || better == Better::Neither {
                            continue;
                        }
                        let Some(Some(v)) = r.cells.get(c) else { continue };
                        if !v.mean.is_finite() {
                            continue;
                        }
                        candidates += 1;
                        let key = if better == Better::Lower { v.mean } else { -v.mean };
                        // Ties (at the printed precision) are all bold.
                        let key = (key * 10f64.powi(r.digits as i32)).round();
                        match &mut best {
                            Some((b, at)) if key == *b => at.push((gi, ri)),
                            Some((b, _)) if key > *b => {}
                            _ => best = Some((key, vec![(gi, ri)])),
                        }
                    }
                }
                // A tie between every candidate (or a single one) marks nothing.
                if let Some((_, at)) = best.filter(|(_, at)| at.len() < candidates) {
                    out.extend(at.into_iter().map(|(g, r)| (g, r, c)));
                }
            }
        }
        out
    }

    fn cell_text(v: &Option<Value>, digits: usize, pm: &str) -> String {
        match v {
            None => "not run".to_string(),
            Some(v) if !v.mean.is_finite() => "n/a".to_string(),
            Some(Value { mean, std: Some(s) }) => format!("{mean:.digits$}{pm}{s:.digits$}"),
            Some(Value { mean, std: None }) => format!("{mean:.digits$}"),
        }
    }

    /// GitHub Markdown: a caption paragraph, then the table.
    pub fn markdown(&self) -> String {
        let bold = self.bold();
        let mut s = format!("**{}.** {}\n\n", self.name, self.caption);
        s += &format!("| Model | Metric | {} |\n", self.columns.join(" | "));
        s += &format!("| --- | --- |{}\n", " --- |".repeat(self.columns.len()));
        for (gi, g) in self.groups.iter().enumerate() {
            for (ri, r) in g.rows.iter().enumerate() {
                let label = if ri == 0 { g.label.as_str() } else { "" };
                let cells: Vec<String> = r
                    .cells
                    .iter()
                    .enumerate()
                    .map(|(c, v)| {
                        let t = Self::cell_text(v, r.digits, " ± ");
                        if bold.contains(&(gi, ri, c)) { format!("**{t}**") } else { t }
                    })
                    .collect();
                s += &format!("| {label} | {} | {} |\n", r.metric, cells.join(" | "));
            }
        }
        s
    }

    /// An HTML fragment: a `<table>` with the caption as `<caption>`, the best cells in `<strong>`;
    /// every text escaped. The report inlines it.
    pub fn html(&self) -> String {
        let esc = |t: &str| t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;");
        let bold = self.bold();
        let mut s = format!("<table class=\"results\" id=\"table-{}\">\n<caption><strong>{}.</strong> {}</caption>\n", esc(&self.name), esc(&self.name), esc(&self.caption));
        s += &format!("<thead><tr><th>Model</th><th>Metric</th>{}</tr></thead>\n<tbody>\n", self.columns.iter().map(|c| format!("<th>{}</th>", esc(c))).collect::<String>());
        for (gi, g) in self.groups.iter().enumerate() {
            for (ri, r) in g.rows.iter().enumerate() {
                s += if ri == 0 { "<tr class=\"group\">" } else { "<tr>" };
                if ri == 0 {
                    s += &format!("<th rowspan=\"{}\">{}</th>", g.rows.len(), esc(&g.label));
                }
                s += &format!("<td>{}</td>", esc(&r.metric));
                for (c, v) in r.cells.iter().enumerate() {
                    let t = esc(&Self::cell_text(v, r.digits, " ± "));
                    s += &if bold.contains(&(gi, ri, c)) { format!("<td><strong>{t}</strong></td>") } else { format!("<td>{t}</td>") };
                }
                s += "</tr>\n";
            }
        }
        s += "</tbody>\n</table>\n";
        s
    }

    /// LaTeX (booktabs, as the paper's tables), in a `table` float with the caption.
    pub fn latex(&self) -> String {
        let bold = self.bold();
        let esc = |t: &str| {
            t.replace('\\', "\\textbackslash{}")
                .replace('&', "\\&")
                .replace('%', "\\%")
                .replace('_', "\\_")
                .replace('#', "\\#")
                .replace('ő', "\\H{o}")
                .replace('é', "\\'e")
                .replace('–', "--")
                .replace('↓', "$\\downarrow$")
                .replace('↑', "$\\uparrow$")
                .replace('ψ', "$\\psi$")
                .replace('±', "$\\pm$")
        };
        let mut s = String::from("\\begin{table}[htbp]\n\\centering\n\\small\n");
        s += &format!("\\begin{{tabular}}{{ll {}}}\n\\toprule\n", "c".repeat(self.columns.len()));
        s += &format!("\\textbf{{Model}} & \\textbf{{Metric}} & {} \\\\\n", self.columns.iter().map(|c| esc(c)).collect::<Vec<_>>().join(" & "));
        for (gi, g) in self.groups.iter().enumerate() {
            s += "\\midrule\n";
            for (ri, r) in g.rows.iter().enumerate() {
                let label = if ri == 0 { format!("\\textbf{{{}}}", esc(&g.label)) } else { String::new() };
                let cells: Vec<String> = r
                    .cells
                    .iter()
                    .enumerate()
                    .map(|(c, v)| {
                        let t = Self::cell_text(v, r.digits, "{\\pm}");
                        match v {
                            // A number, in math mode (bold where it is the best).
                            Some(v) if v.mean.is_finite() => {
                                if bold.contains(&(gi, ri, c)) { format!("$\\mathbf{{{t}}}$") } else { format!("${t}$") }
                            }
                            // "not run" / "n/a": text.
                            _ => esc(&t),
                        }
                    })
                    .collect();
                s += &format!("{label} & {} & {} \\\\\n", esc(&r.metric), cells.join(" & "));
            }
        }
        s += "\\bottomrule\n\\end{tabular}\n";
        s += &format!("\\caption{{{}}}\n\\label{{tab:flypipe_{}}}\n\\end{{table}}\n", esc(&self.caption), self.name);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> Table {
        let v = |m: f64, s: f64| Some(Value { mean: m, std: Some(s) });
        Table {
            name: "t".into(),
            columns: vec!["a".into(), "b".into()],
            column_better: vec![],
            groups: vec![
                Group { label: "X".into(), rows: vec![MetricRow { metric: "err ↓".into(), cells: vec![v(1.0, 0.1), v(5.0, 0.5)], compare: Some("err".into()), better: Better::Lower, digits: 2 }] },
                Group {
                    label: "Y_1".into(),
                    rows: vec![
                        MetricRow { metric: "err ↓".into(), cells: vec![v(2.0, 0.2), None], compare: Some("err".into()), better: Better::Lower, digits: 2 },
                        MetricRow { metric: "survival ↑".into(), cells: vec![v(0.5, 0.1), Some(Value { mean: 1.0, std: None })], compare: Some("surv".into()), better: Better::Higher, digits: 2 },
                    ],
                },
            ],
            caption: "A & B 50%".into(),
        }
    }

    #[test]
    fn the_best_mean_per_column_and_tag_is_bold() {
        let md = table().markdown();
        // Column b: X is the only one run, with no rival to beat.
        assert!(md.contains("| X | err ↓ | **1.00 ± 0.10** | 5.00 ± 0.50 |"), "{md}");
        assert!(md.contains("| Y_1 | err ↓ | 2.00 ± 0.20 | not run |"), "{md}");
        // Another tag competes on its own, and a row alone in its tag has no rival to beat.
        assert!(md.contains("|  | survival ↑ | 0.50 ± 0.10 | 1.00 |"), "{md}");
    }

    #[test]
    fn html_escapes_text_and_marks_the_best() {
        let h = table().html();
        assert!(h.contains("<caption><strong>t.</strong> A &amp; B 50%</caption>"), "{h}");
        assert!(h.contains("<th rowspan=\"2\">Y_1</th><td>err ↓</td><td>2.00 ± 0.20</td><td>not run</td>"), "{h}");
        assert!(h.contains("<td><strong>1.00 ± 0.10</strong></td>"), "{h}");
        assert_eq!(h.matches("<strong>").count(), 2, "{h}");
    }

    #[test]
    fn a_tie_between_all_marks_nothing() {
        let mut t = table();
        t.groups[1].rows[0].cells[0] = t.groups[0].rows[0].cells[0];
        let md = t.markdown();
        assert!(md.contains("| X | err ↓ | 1.00 ± 0.10 |"), "{md}");
    }

    #[test]
    fn latex_escapes_and_marks() {
        let tex = table().latex();
        assert!(tex.contains("\\textbf{Y\\_1} & err $\\downarrow$ & $2.00{\\pm}0.20$ & not run \\\\"), "{tex}");
        assert!(tex.contains("$\\mathbf{1.00{\\pm}0.10}$"), "{tex}");
        assert!(tex.contains("\\caption{A \\& B 50\\%}"), "{tex}");
    }

    #[test]
    fn sample_std_over_seeds() {
        let v = Value::over(&[1.0, 3.0]).unwrap();
        assert_eq!((v.mean, v.std), (2.0, Some(2f64.sqrt())));
        assert_eq!(Value::over(&[4.0]).unwrap().std, None);
        assert!(Value::over(&[]).is_none());
    }
}
