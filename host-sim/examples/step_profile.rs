//! Instructions per controller step, the figure that repeats on a noisy
//! machine: the firmware's controller (MM over the identity and the learned
//! pair of `core/presets/models.ifm`, H = 30, 3 re-linearisations, the
//! node's configuration) drives the test course on the test terrain in
//! closed loop, every step through one function that callgrind counts
//! alone:
//!
//! ```text
//! cargo build --release -p infeat-sim --example step_profile
//! valgrind --tool=callgrind --toggle-collect='*controller_step*' \
//!     target/release/examples/step_profile f64 300
//! callgrind_annotate --inclusive=yes callgrind.out.<pid> | head -40
//! ```
//!
//! The instructions per step are the collected total over the steps it
//! prints; `f32` runs the microcontroller's scalar on the host. A third
//! argument `unbounded` drops the command-aware feature bounds
//! (`FeatureBounds::Unbounded`, the paper's formulation), to see what they
//! cost.

use infeat::controller::{Controller, ControllerConfig, FeatureBounds, StepReport};
use infeat::model_file::ModelFile;
use infeat::node::preset;
use infeat::path::Path;
use infeat::{Pose, Scalar, State, Twist};
use infeat_sim::wire::hil::FIRMWARE_MODELS;
use infeat_sim::world::course::{course_start, test_course};
use infeat_sim::world::plant::{MeasurementNoise, Plant, Terrain, Vehicle};

type Mm2<T> = Controller<T, 2, 20, 30, 60, 90, 256>;

/// One step: the only function callgrind collects.
#[inline(never)]
fn controller_step<T: Scalar>(ctrl: &mut Mm2<T>, measured: &State<T>) -> StepReport<T> {
    ctrl.step(measured)
}

fn run<T: Scalar>(steps: usize, bounds: FeatureBounds) -> anyhow::Result<usize> {
    let file = ModelFile::<T>::decode(FIRMWARE_MODELS)
        .map_err(|e| anyhow::anyhow!("core/presets/models.ifm: {e}"))?;
    let course = test_course();
    let waypoints: Vec<[T; 2]> = course.iter().map(|p| [T::of(p[0]), T::of(p[1])]).collect();
    let path = Path::new(&waypoints).map_err(|e| anyhow::anyhow!("course: {e:?}"))?;
    let mut ctrl = Box::new(Mm2::<T>::unconfigured());
    let config = ControllerConfig {
        feature_bounds: bounds,
        ..preset::config_for(&file)
    };
    ctrl.configure_from_file(config, &file, path)
        .map_err(|e| anyhow::anyhow!("controller: {e}"))?;
    let mut plant = Plant::checked(
        Vehicle::default(),
        Terrain::test(),
        course_start(&course),
        MeasurementNoise::default(),
        7,
    )?;
    let of = |x: f64| T::of(x);
    let mut done = 0;
    for _ in 0..steps {
        let m = plant.measure();
        let measured = State {
            pose: Pose {
                x: of(m.pose.x),
                y: of(m.pose.y),
                theta: of(m.pose.theta),
            },
            twist: Twist {
                v: of(m.twist.v),
                omega: of(m.twist.omega),
            },
        };
        let r = controller_step(&mut ctrl, &measured);
        done += 1;
        let command = Twist {
            v: r.command.v.to_f64(),
            omega: r.command.omega.to_f64(),
        };
        plant.step(command, 0.1);
    }
    Ok(done)
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let scalar = args.next().unwrap_or_else(|| "f64".into());
    let steps: usize = match args.next() {
        Some(s) => s
            .parse()
            .map_err(|_| anyhow::anyhow!("steps: not a number: {s}"))?,
        None => 300,
    };
    let bounds = match args.next().as_deref() {
        None | Some("command-aware") => FeatureBounds::CommandAware,
        Some("unbounded") => FeatureBounds::Unbounded,
        Some(other) => anyhow::bail!("bounds: command-aware or unbounded, not {other}"),
    };
    let done = match scalar.as_str() {
        "f64" => run::<f64>(steps, bounds)?,
        "f32" => run::<f32>(steps, bounds)?,
        other => anyhow::bail!("scalar: f64 or f32, not {other}"),
    };
    println!("step_profile: {done} steps in {scalar}, feature bounds {bounds:?}");
    Ok(())
}
