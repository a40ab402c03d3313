//! The controller binary: the passivity-based visual feedback law with the saturation-type
//! robust term as a process of the loop ([`controller::process::ControllerProcess`] run by
//! the executive's node driver).

fn main() -> std::process::ExitCode {
    runtime::driver::main::<controller::process::ControllerProcess>(
        "Passivity-based visual feedback with the saturation-type robust torque law",
    )
}
