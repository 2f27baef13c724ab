//! The training figure: training and validation loss per epoch of the four
//! networks.

use crate::learning::training::{EpochReport, NetworkRole};
use crate::report::charts::{chart_grid, Chart, Series};

/// Training and validation loss per epoch of the four networks.
pub fn training_svg(history: &[EpochReport]) -> String {
    let mut charts = Vec::new();
    for role in [NetworkRole::Forward, NetworkRole::Inverse] {
        for ch in infeat::Channel::ALL {
            let of = |f: fn(&EpochReport) -> f64| -> Vec<[f64; 2]> {
                history
                    .iter()
                    .filter(|r| r.role == role && r.channel == ch)
                    .map(|r| [r.epoch as f64, f(r)])
                    .collect()
            };
            let unit = match (role, ch) {
                (NetworkRole::Forward, infeat::Channel::Speed) => "m/s²",
                (NetworkRole::Forward, infeat::Channel::TurnRate) => "rad/s²",
                (NetworkRole::Inverse, infeat::Channel::Speed) => "m/s",
                (NetworkRole::Inverse, infeat::Channel::TurnRate) => "rad/s",
            };
            let channel = match ch {
                infeat::Channel::Speed => "speed",
                infeat::Channel::TurnRate => "turn rate",
            };
            charts.push(Chart {
                title: format!("{role} model, {channel} channel"),
                x_label: "epoch".into(),
                y_label: format!("mean |error| ({unit})"),
                series: vec![
                    Series::new("training split", "#1f77b4", of(|r| r.train_loss)),
                    Series::new("validation split", "#ff7f0e", of(|r| r.validation_loss)),
                ],
                ..Chart::default()
            });
        }
    }
    chart_grid(&charts, 2)
}

#[cfg(test)]
mod tests {
    use infeat::Channel;

    use super::super::fixtures::check;
    use super::*;

    #[test]
    fn training_shows_its_labels() {
        let mut history = Vec::new();
        for role in [NetworkRole::Forward, NetworkRole::Inverse] {
            for channel in Channel::ALL {
                for epoch in 1..=5 {
                    history.push(EpochReport {
                        channel,
                        role,
                        epoch,
                        epochs: 5,
                        train_loss: 1.0 / epoch as f64,
                        validation_loss: 1.2 / epoch as f64,
                    });
                }
            }
        }
        let titles: Vec<String> = [NetworkRole::Forward, NetworkRole::Inverse]
            .iter()
            .flat_map(|role| {
                ["speed", "turn rate"].map(|channel| format!("{role} model, {channel} channel"))
            })
            .collect();
        let mut expected = vec![
            "epoch",
            "mean |error| (m/s²)",
            "mean |error| (rad/s²)",
            "mean |error| (m/s)",
            "mean |error| (rad/s)",
            "training split",
            "validation split",
        ];
        expected.extend(titles.iter().map(String::as_str));
        check(&training_svg(&history), &expected);
    }
}
