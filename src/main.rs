use clap::Parser;

fn main() {
    let cli = flicker::cli::Cli::parse();
    if let Err(e) = flicker::cli::execute(cli) {
        eprintln!("flicker: {e}");
        std::process::exit(e.exit_code());
    }
}
