use clap::Parser;
use clap::error::ErrorKind;

fn main() {
    let cli = match flicker::cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => command_line_error(e),
    };
    if let Err(e) = flicker::cli::execute(cli) {
        eprintln!("flicker: {e}");
        std::process::exit(e.exit_code());
    }
}

/// Help and version as clap prints them; every other command-line error as one
/// line (clap's first line and its tip), exit code 2, like every input error.
fn command_line_error(e: clap::Error) -> ! {
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        e.exit()
    }
    let text = e.render().to_string();
    // The first paragraph: the error, with what it lists (missing arguments,
    // possible values) on the lines below it.
    let first: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.is_empty())
        .collect();
    let first = first.join(" ");
    let first = first.strip_prefix("error: ").unwrap_or(&first);
    let tip = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("tip: "))
        .map(|t| format!("; {t}"))
        .unwrap_or_default();
    eprintln!("flicker: {first}{tip} (see flicker --help)");
    std::process::exit(2)
}
