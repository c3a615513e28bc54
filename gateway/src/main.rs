fn main() {
    eprintln!("gateway: not yet implemented (issue 4)");
    std::process::exit(2);
}
