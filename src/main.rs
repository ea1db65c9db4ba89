//! The `saltation` command line: parse, build, dispatch, report errors.
//! The only place that prints.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use saltation::scene::{self, Scene};
use saltation::sim::{self, driver::Progress};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "saltation", version, about = "Snow saltation: LES and column model sharing one grain engine")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one scene (none: the built-in default scene) and write a run directory.
    Run {
        /// Scene file (TOML); omitted: the built-in default scene.
        scene: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
        /// Override a scene key, e.g. --set forcing.u_star=0.6 (repeatable).
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        set: Vec<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Print the default scene as commented TOML (every key, unit, default, range).
    Scene {
        /// Override keys before printing.
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        set: Vec<String>,
    },
}

fn progress_bar(quiet: bool, duration: f64) -> ProgressBar {
    if quiet || std::env::var_os("CI").is_some() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new((duration * 1000.0) as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {msg} (ETA {eta})")
            .expect("valid template"),
    );
    bar
}

fn cmd_run(scene_path: Option<PathBuf>, out: PathBuf, set: Vec<String>, quiet: bool) -> Result<()> {
    let scene = Scene::load(scene_path.as_deref(), &set)?;
    let bar = progress_bar(quiet, scene.run.duration);
    let mut on_progress = |p: &Progress| {
        bar.set_position((p.time.max(0.0) * 1000.0) as u64);
        bar.set_message(format!(
            "t = {:.2} s, {} parcels, u*s = {:.3} m/s",
            p.time, p.parcels, p.u_star_s
        ));
    };
    let output = sim::run_scene(&scene, &mut on_progress)?;
    bar.finish_and_clear();
    saltation::io::write_run(&out, &scene, &output)
        .with_context(|| format!("writing run directory {}", out.display()))?;
    let s = &output.summary;
    println!("model              {}", s.model);
    println!("u*                 {:.3} m s-1", s.u_star);
    println!("Q                  {:.5} ± {:.5} kg m-1 s-1", s.q, s.q_sd);
    println!("u*,eq              {:.4} ± {:.4} m s-1", s.u_star_eq, s.u_star_eq_sd);
    println!("mass aloft         {:.4e} kg m-2", s.mass_aloft);
    match s.time_to_steady_s {
        Some(t) => println!("steady after       {t:.2} s of saltation"),
        None => println!("steady             no (ran {:.2} s)", s.simulated_s),
    }
    println!("wall time          {:.2} s", s.wall_time_s);
    println!("written            {}", out.display());
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run {
            scene,
            out,
            set,
            quiet,
        } => cmd_run(scene, out, set, quiet),
        Command::Scene { set } => {
            if set.is_empty() {
                print!("{}", scene::documented_default());
                Ok(())
            } else {
                Scene::default()
                    .with_overrides(&set)
                    .map(|s| print!("{}", s.to_toml()))
                    .map_err(Into::into)
            }
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            ExitCode::from(2)
        }
    }
}
