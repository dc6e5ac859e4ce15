//! The ffsweep binary: the command line of [`ffsweep::cli`].

fn main() -> std::process::ExitCode {
    ffsweep::cli::main()
}
