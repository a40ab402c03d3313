//! The plant binary: the robot and its eye-in-hand camera as a process of the loop
//! ([`plant::process::PlantProcess`] run by the executive's node driver).

fn main() -> std::process::ExitCode {
    runtime::driver::main::<plant::process::PlantProcess>(
        "The robot and its eye-in-hand camera (hardware-in-the-loop stand-in)",
    )
}
