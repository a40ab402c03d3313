//! The observer binary: the nonlinear visual motion observer as a process of the loop
//! ([`observer::process::ObserverProcess`] run by the executive's node driver).

fn main() -> std::process::ExitCode {
    runtime::driver::main::<observer::process::ObserverProcess>(
        "The nonlinear visual motion observer, eqs. (17) and (23)",
    )
}
