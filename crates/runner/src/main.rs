//! `flypipe`: the command line over the runner library.

use anyhow::Result;
use clap::{Parser, Subcommand};
use flypipe::commands;
use flypipe::executor::ExecutorKind;
use flypipe::project::Project;
use flypipe::run::{run, Outcome, RunOptions};
use flypipe::status::{assess, status_lines, why_lines};
use flypipe::ui::Ui;
use std::path::PathBuf;
use std::process::ExitCode;

/// flypipe: the FlyGM study as a content-hashed pipeline.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// The pipeline file.
    #[arg(long, short = 'f', default_value = "pipeline.yaml", global = true)]
    file: PathBuf,
    /// Profile (toy, demo, paper); default: the file's `default_profile`.
    #[arg(long, short = 'p', global = true)]
    profile: Option<String>,
    /// Override one parameter: STAGE.KEY=VALUE (also STAGE.matrix.AXIS=[...], STAGE.deps=[...]).
    #[arg(short = 'S', value_name = "STAGE.KEY=VALUE", global = true)]
    set: Vec<String>,
    /// A named experiment (`experiments/NAME.yaml`): its overrides on its profile, its own lock
    /// file; `run` without targets builds its `run` list.
    #[arg(long, short = 'e', value_name = "NAME", global = true)]
    experiment: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Bring instances up to date: `all`, or stages / instances and whatever depends on them.
    Run {
        /// `all`, `STAGE`, `STAGE[axis=value,...]` (with `-e`, default: the experiment's `run`).
        targets: Vec<String>,
        /// Show what would run; run nothing.
        #[arg(long, short = 'n')]
        dry_run: bool,
        /// Rerun these even if cached.
        #[arg(long, value_name = "STAGE")]
        force: Vec<String>,
        /// Stop after this stage (run it and what it needs only).
        #[arg(long, value_name = "STAGE")]
        until: Option<String>,
        /// Instances to run at once (default: the machine's cores; each instance gets the cores
        /// the running ones leave).
        #[arg(long, short = 'j')]
        jobs: Option<usize>,
        /// Plain lines even on a terminal.
        #[arg(long)]
        plain: bool,
        /// Where the stages run: `local` (child processes here) or `slurm` (one job per stale
        /// instance, job arrays per stage); default: `executor.kind` of pipeline.yaml.
        #[arg(long, value_name = "local|slurm")]
        executor: Option<String>,
    },
    /// Build one instance from its task spec (what a Slurm job runs; not for interactive use).
    #[command(hide = true)]
    Task {
        /// The task spec (`cache/jobs/KEY.task.json`).
        spec: PathBuf,
    },
    /// Every instance: fresh or stale, and why.
    Status,
    /// Which fields of a stage's key changed since the last run.
    Why {
        /// `STAGE` or `STAGE[axis=value,...]`.
        selector: String,
    },
    /// The stage graph (text, or Graphviz DOT with --dot).
    Dag {
        /// Graphviz DOT output.
        #[arg(long)]
        dot: bool,
    },
    /// Rehash the whole cache; report (and quarantine) entries whose bytes no longer match.
    Verify,
    /// Remove cache entries no profile's lock file (pipeline.lock, pipeline.PROFILE.lock) references.
    Gc {
        /// Show what would be removed.
        #[arg(long, short = 'n')]
        dry_run: bool,
        /// Also remove failed-run logs, resumable scratch state and Slurm's own job logs.
        #[arg(long)]
        all: bool,
    },
    /// The named experiments (`experiments/*.yaml`): name, profile, question, overrides.
    Experiments,
    /// Where a stage's outputs are.
    Show {
        /// `STAGE` or `STAGE[axis=value,...]`.
        selector: String,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match real_main(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn print(lines: &[String]) {
    for l in lines {
        println!("{l}");
    }
}

fn real_main(cli: Cli) -> Result<ExitCode> {
    if let Command::Task { spec } = &cli.command {
        // On a compute node: no project to open, only the spec the runner wrote.
        return Ok(ExitCode::from(flypipe::task::run_task(spec)? as u8));
    }
    let root = flypipe::pipeline::project_root(&cli.file);
    if let Command::Experiments = &cli.command {
        print(&commands::experiments(&root)?);
        return Ok(ExitCode::SUCCESS);
    }
    let experiment = cli.experiment.as_deref().map(|n| flypipe::experiment::Experiment::load(&root, n)).transpose()?;
    let project = Project::open_with(&cli.file, cli.profile.as_deref(), experiment.as_ref(), &cli.set)?;
    match cli.command {
        Command::Task { .. } | Command::Experiments => unreachable!("handled above"),
        Command::Run { mut targets, dry_run, force, mut until, jobs, plain, executor } => {
            if let Some(e) = &experiment {
                if targets.is_empty() {
                    targets = e.run.clone();
                }
                until = until.or_else(|| e.until.clone());
            }
            anyhow::ensure!(!targets.is_empty(), "run: name what to run (`all`, a stage, an instance){}", if experiment.is_some() { "; the experiment lists nothing under `run`" } else { "" });
            let ui = Ui::new(plain);
            let executor = executor.map(|e| ExecutorKind::parse(&e)).transpose().map_err(anyhow::Error::msg)?;
            let slurm = executor.unwrap_or(project.pipeline().executor.kind) == ExecutorKind::Slurm;
            // Locally one instance per core; through Slurm, whatever is ready (Slurm queues it).
            let jobs = jobs.unwrap_or_else(|| if slurm { usize::MAX } else { std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1) });
            let opts = RunOptions { targets, dry_run, force, until, jobs, executor };
            let report = run(&project, &opts, &ui)?;
            let failed = report.count(|o| matches!(o, Outcome::Failed(_)));
            let skipped = report.count(|o| matches!(o, Outcome::Skipped(_)));
            ui.line(&format!(
                "{}: {} ran, {} cached, {} would run, {failed} failed, {skipped} skipped",
                project.pipeline().profile,
                report.count(|o| *o == Outcome::Ran),
                report.count(|o| *o == Outcome::Cached),
                report.count(|o| *o == Outcome::WouldRun),
            ));
            Ok(if failed + skipped > 0 { ExitCode::from(1) } else { ExitCode::SUCCESS })
        }
        Command::Status => {
            print(&status_lines(&assess(&project)?));
            if let Some(line) = flypipe::status::LockAge::of(&project)?.and_then(|a| a.line()) {
                println!("{line}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Why { selector } => {
            print(&why_lines(&project, &assess(&project)?, &selector)?);
            Ok(ExitCode::SUCCESS)
        }
        Command::Dag { dot } => {
            print!("{}", commands::dag(&project, dot));
            Ok(ExitCode::SUCCESS)
        }
        Command::Verify => {
            let (lines, bad) = commands::verify(&project)?;
            print(&lines);
            Ok(if bad > 0 { ExitCode::from(1) } else { ExitCode::SUCCESS })
        }
        Command::Gc { dry_run, all } => {
            print(&commands::gc(&project, dry_run, all)?);
            Ok(ExitCode::SUCCESS)
        }
        Command::Show { selector } => {
            print(&commands::show(&project, &selector)?);
            Ok(ExitCode::SUCCESS)
        }
    }
}
