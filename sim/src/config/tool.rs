//! The suction tool on the flange (`[tool]` in `assets/robot.toml`): the tool body, the
//! paper's single cup and the array pad of the generated scenes.

use super::{finite, positive};
use anyhow::{Context, Result, ensure};
use serde::Deserialize;

/// The suction tool on the flange.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolConfig {
    /// Tip distance beyond the flange along the tool axis (flange +x).
    pub offset: f64,
    /// Radius of the tool body (m): the flange link's collision capsule and the contact
    /// sensor's disc at the tip.
    pub body_radius: f32,
    /// How far the contact sensor reaches beyond the tip (m).
    pub sensor_depth: f32,
    /// Natural frequency of the elastic hold (Hz): how stiffly the parcel follows.
    pub grip_frequency: f32,
    /// The suction is lost once the parcel is this far from where the tool holds it (m).
    pub grip_slip: f32,
    /// The paper's tool: one cup (the `paper` family).
    pub cup: PadConfig,
    /// An array of cups on a pad, each with its own valve (the generated families).
    pub pad: PadConfig,
}

/// When a cup of a pad seals on the picked face.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Seal {
    /// Any touch of the contact sensor seals every cup: the paper's simulator.
    Contact,
    /// A cup seals only where its whole rim lies on the face, within its tilt and
    /// stroke.
    Rim,
}

/// A set of suction cups on one plate: where they sit and what each holds.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PadConfig {
    /// The plate's width (along the tool's y) and height (along its z), centred on the
    /// tool axis (m): every cup lies on it.
    pub size: [f32; 2],
    /// Cup centres in the pad plane (m): (along the tool's y, along its z), the tool axis
    /// through (0, 0).
    pub cups: Vec<[f32; 2]>,
    /// Effective suction radius of each cup (m).
    pub cup_radius: f32,
    /// The data sheet's holding force of one cup (N) at `rated_vacuum`: the pressure
    /// difference times the cup's effective area, without a safety factor.
    pub rated_force: f32,
    /// The pressure difference at which `rated_force` is stated (kPa).
    pub rated_vacuum: f32,
    /// The pressure difference the vacuum supply holds under a sealed cup (kPa).
    pub vacuum: f32,
    /// Divides the theoretical holding force (2 for porous cardboard).
    pub safety_factor: f32,
    /// Friction coefficient of a cup's lip on the face.
    pub friction: f32,
    /// Largest angle between the tool axis and the face's inward normal at which a cup
    /// still seals (rad).
    pub max_tilt: f32,
    /// How far a bellows cup gives along its axis (m): a cup seals while its lip lies
    /// within this of the face plane.
    pub stroke: f32,
    /// When a cup seals.
    pub seal: Seal,
}

impl PadConfig {
    /// Holding force of one sealed cup along its axis (N): the rated force scaled to the
    /// supply's vacuum (the force is the pressure difference times the area), divided by
    /// the safety factor.
    pub fn cup_force(&self) -> f32 {
        self.rated_force * (self.vacuum / self.rated_vacuum) / self.safety_factor
    }

    /// Checks the pad: cups that fit it without overlapping, positive forces.
    pub fn validate(&self, key: &str) -> Result<()> {
        ensure!(
            !self.cups.is_empty(),
            "{key}.cups is empty: give at least one cup centre [y, z] in metres"
        );
        for (i, cup) in self.cups.iter().enumerate() {
            finite(&format!("{key}.cups[{i}]"), &cup.map(f64::from))?;
        }
        positive(&format!("{key}.cup_radius"), self.cup_radius.into())?;
        positive(&format!("{key}.rated_force"), self.rated_force.into())?;
        for (name, vacuum) in [("vacuum", self.vacuum), ("rated_vacuum", self.rated_vacuum)] {
            positive(&format!("{key}.{name}"), vacuum.into()).context(
                "a vacuum is the pressure difference under a sealed cup, in kPa (60 for 60 % \
                 relative vacuum)",
            )?;
            ensure!(
                vacuum < 101.325,
                "{key}.{name} = {vacuum} kPa is more than the atmosphere's pressure: give \
                 the pressure difference under a sealed cup, below 101.3 kPa"
            );
        }
        ensure!(
            self.safety_factor.is_finite() && self.safety_factor >= 1.0,
            "{key}.safety_factor must be at least 1, got {}",
            self.safety_factor
        );
        positive(&format!("{key}.friction"), self.friction.into())?;
        ensure!(
            self.max_tilt.is_finite()
                && (0.0..std::f32::consts::FRAC_PI_4).contains(&self.max_tilt),
            "{key}.max_tilt must be an angle in 0..pi/4 rad (beyond, the face the tool axis \
             enters is no longer the one pressed), got {}",
            self.max_tilt
        );
        positive(&format!("{key}.stroke"), self.stroke.into())?;
        for (axis, extent) in ["width", "height"].into_iter().zip(self.size) {
            positive(&format!("{key}.size ({axis})"), extent.into())?;
        }
        let [half_w, half_h] = self.size.map(|e| e / 2.0);
        for (i, [y, z]) in self.cups.iter().enumerate() {
            ensure!(
                y.abs() + self.cup_radius <= half_w + 1e-6
                    && z.abs() + self.cup_radius <= half_h + 1e-6,
                "{key}.cups[{i}] = [{y}, {z}]: a cup of radius {} m does not fit the \
                 {} x {} m pad (its rim must lie within +-{half_w} m along y and \
                 +-{half_h} m along z); move it inwards or enlarge {key}.size",
                self.cup_radius,
                self.size[0],
                self.size[1]
            );
        }
        let gap = 2.0 * self.cup_radius;
        for (i, a) in self.cups.iter().enumerate() {
            for (j, b) in self.cups.iter().enumerate().skip(i + 1) {
                let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
                ensure!(
                    d >= gap,
                    "{key}.cups[{i}] {a:?} and [{j}] {b:?} are {d:.3} m apart: cups of \
                     radius {} m overlap below {gap:.3} m; space them further or use \
                     smaller cups",
                    self.cup_radius
                );
            }
        }
        Ok(())
    }
}

impl ToolConfig {
    /// Checks the tool and both pads.
    pub fn validate(&self) -> Result<()> {
        positive("tool.offset", self.offset)?;
        positive("tool.body_radius", self.body_radius.into())?;
        positive("tool.sensor_depth", self.sensor_depth.into())?;
        positive("tool.grip_frequency", self.grip_frequency.into())?;
        positive("tool.grip_slip", self.grip_slip.into())?;
        self.cup.validate("tool.cup")?;
        self.pad.validate("tool.pad")
    }
}
