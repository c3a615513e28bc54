use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Output folder for rftca_controller.fmu and admire_plant.fmu.
    #[arg(long, default_value = "target/fmu")]
    out: PathBuf,
    /// The FMU shared object (default: librftca_fmu.so beside this executable).
    #[arg(long, value_name = "FILE")]
    binary: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<(), String> {
    let binary = match a.binary {
        Some(b) => b,
        None => std::env::current_exe()
            .map_err(|e| format!("cannot locate this executable: {e}"))?
            .with_file_name("librftca_fmu.so"),
    };
    for p in rftca::fmi::pack::pack(&rftca::fmi::models(), &binary, &a.out)? {
        println!("{}", p.display());
    }
    Ok(())
}
