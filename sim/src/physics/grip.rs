//! The suction grip: which cups of the tool seal on the picked face, what they hold
//! together, and the joint between the tool and the held parcel whose force is limited
//! to that; the parcel stays a dynamic body and drops when the load exceeds the hold.
//!
//! The hold model (docs/gripper.md): each sealed cup pulls with at most F along the tool
//! axis and rubs with at most mu F along the face. The load is the parcel's weight at its
//! centre of mass, taken about the sealed cups' centroid: a pull P along the axis, a
//! shear S along the face, a peeling moment M about a line in the face and a twist T
//! about the axis. The parcel is held while P / sum F + M / M_max <= 1 and
//! S / (mu sum F) + T / T_max <= 1, with M_max the cups' pull about the pad's far edge and
//! T_max their friction about the centroid (Dex-Net 3.0's suction constraints, summed over
//! the cups, with a linear interaction of force and moment).

use crate::config::{PadConfig, SceneFamily, Seal, ToolConfig};
use rapier3d::math::{Pose, Vector};
use rapier3d::prelude::*;

/// The tool of one episode: its cups and how stiffly it holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Grip {
    pad: PadConfig,
    /// Natural frequency of the hold's spring (Hz).
    frequency: f32,
    /// The grip is lost once the parcel sits this far from where the tool holds it (m).
    pub slip: f32,
}

/// The cups that sealed on one grasp, in the pad plane, and what each holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Hold {
    /// Centres of the sealed cups (tool y, tool z), m.
    pub cups: Vec<[f32; 2]>,
    /// Pull of one cup along the axis (N).
    pub cup_force: f32,
    friction: f32,
    cup_radius: f32,
}

impl Grip {
    /// The tool that `family` is unloaded with: the paper's cup for `paper`, the pad for
    /// the generated families.
    pub fn new(tool: &ToolConfig, family: SceneFamily) -> Self {
        let pad = if family.uses_paper_cup() {
            &tool.cup
        } else {
            &tool.pad
        };
        Self {
            pad: pad.clone(),
            frequency: tool.grip_frequency,
            slip: tool.grip_slip,
        }
    }

    /// The pad (or the paper's single cup) this tool has.
    pub fn pad(&self) -> &PadConfig {
        &self.pad
    }

    /// How many cups the tool has.
    pub fn cups(&self) -> usize {
        self.pad.cups.len()
    }

    /// The cups that seal when the tool at `tool` presses on the box of half extents
    /// `half` at `parcel`: each cup whose lip lies on the face the tool axis points into,
    /// within the cups' tilt and stroke (every cup, for [`Seal::Contact`]).
    pub fn seal(&self, tool: &Pose, parcel: &Pose, half: Vector) -> Hold {
        let pad = &self.pad;
        let cups = match pad.seal {
            Seal::Contact => pad.cups.clone(),
            Seal::Rim => {
                let to_box = parcel.inverse() * *tool;
                let axis = to_box.rotation * Vector::X;
                let k = (0..3)
                    .max_by(|&a, &b| axis[a].abs().total_cmp(&axis[b].abs()))
                    .unwrap_or(0);
                let cos_tilt = axis[k].abs();
                // The face the axis enters: its outward normal opposes the axis.
                let face = -axis[k].signum() * half[k];
                let fits = |point: Vector| {
                    let t = (face - point[k]) / axis[k];
                    let on_face = point + axis * t;
                    let rim = pad.cup_radius / cos_tilt;
                    t.abs() <= pad.stroke
                        && (0..3)
                            .filter(|&i| i != k)
                            .all(|i| on_face[i].abs() + rim <= half[i])
                };
                if cos_tilt < pad.max_tilt.cos() {
                    Vec::new()
                } else {
                    pad.cups
                        .iter()
                        .copied()
                        .filter(|&[y, z]| fits(to_box * Vector::new(0.0, y, z)))
                        .collect()
                }
            }
        };
        Hold {
            cups,
            cup_force: pad.cup_force(),
            friction: pad.friction,
            cup_radius: pad.cup_radius,
        }
    }

    /// The joint holding a parcel at `frame` in the tool link's frame (body 1 = the tool
    /// link, body 2 = the parcel) with the force `hold` allows. The tool axis is the
    /// link's x axis.
    pub fn joint(&self, hold: &Hold, frame: Pose) -> GenericJoint {
        let omega = 2.0 * std::f32::consts::PI * self.frequency;
        let normal = hold.total_force();
        let shear = normal * hold.friction;
        let reach = hold
            .cups
            .iter()
            .map(|[y, z]| y.hypot(*z))
            .fold(0.0, f32::max);
        let torque = shear * (reach + hold.cup_radius);
        let axes = [
            (JointAxis::LinX, normal),
            (JointAxis::LinY, shear),
            (JointAxis::LinZ, shear),
            (JointAxis::AngX, torque),
            (JointAxis::AngY, torque),
            (JointAxis::AngZ, torque),
        ];
        let mut joint = GenericJointBuilder::new(JointAxesMask::empty())
            .local_frame1(frame)
            .local_frame2(Pose::IDENTITY)
            .contacts_enabled(false);
        for (axis, limit) in axes {
            joint = joint
                .motor_model(axis, MotorModel::AccelerationBased)
                .motor_position(axis, 0.0, omega * omega, 2.0 * omega)
                .motor_max_force(axis, limit);
        }
        joint.build()
    }
}

impl Hold {
    /// Whether no cup sealed.
    pub fn is_empty(&self) -> bool {
        self.cups.is_empty()
    }

    /// Pull of all sealed cups along the axis (N).
    pub fn total_force(&self) -> f32 {
        self.cup_force * self.cups.len() as f32
    }

    /// The largest peeling moment (N m) about the line along `moment`'s in-plane part
    /// that the sealed cups resist. Turning the parcel that way lifts its face off the
    /// pad where `u . p` is large (u = x cross the moment's direction): it pivots on the
    /// lip of the cup with the smallest `u . p`, and each cup pulls with its lever from
    /// there.
    fn peel_capacity(&self, moment: Vector) -> f32 {
        let peel = moment.y.hypot(moment.z);
        if peel == 0.0 {
            return f32::INFINITY;
        }
        let u = Vector::new(0.0, -moment.z, moment.y) / peel;
        let levers: Vec<f32> = self.cups.iter().map(|[y, z]| u.y * y + u.z * z).collect();
        let pivot = levers.iter().copied().fold(f32::INFINITY, f32::min) - self.cup_radius;
        levers.iter().map(|l| self.cup_force * (l - pivot)).sum()
    }

    /// How much of the hold a static load uses: `force` (N) acting at `at` (m), both in
    /// the tool frame (axis x, pad plane y z, origin at the pad's centre). Above 1 the
    /// parcel is lost.
    pub fn load(&self, force: Vector, at: Vector) -> f32 {
        if self.cups.is_empty() {
            return f32::INFINITY;
        }
        let n = self.cups.len() as f32;
        let [gy, gz] = self
            .cups
            .iter()
            .fold([0.0, 0.0], |[a, b], [y, z]| [a + y / n, b + z / n]);
        let moment = (at - Vector::new(0.0, gy, gz)).cross(force);
        let pull = force.x.max(0.0);
        let shear = force.y.hypot(force.z);
        let peel = moment.y.hypot(moment.z);
        let twist = moment.x.abs();
        let total = self.total_force();
        let peel_capacity = self.peel_capacity(moment);
        let twist_capacity: f32 = self
            .cups
            .iter()
            .map(|[y, z]| {
                self.friction
                    * self.cup_force
                    * ((y - gy).hypot(z - gz) + 2.0 / 3.0 * self.cup_radius)
            })
            .sum();
        let axial = pull / total + peel / peel_capacity;
        let lateral = shear / (self.friction * total) + twist / twist_capacity;
        axial.max(lateral)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EnvConfig;
    use rapier3d::math::Rot3;

    /// The catalogue's heaviest carton, 0.6 x 0.4 x 0.4 m of books: 23 kg.
    const HEAVY: f32 = 23.0;

    fn grip(family: SceneFamily) -> Grip {
        Grip::new(&EnvConfig::default().robot.tool, family)
    }

    /// The hold and its load for a front pick (tool axis +x) whose pad centre lies at
    /// (`y`, `z`) on the front face of an upright carton of `size` (width along y, height,
    /// depth along x) centred at the origin.
    fn front_pick(family: SceneFamily, size: [f32; 3], y: f32, z: f32) -> (Hold, f32) {
        front_pick_of(HEAVY, family, size, y, z)
    }

    fn front_pick_of(
        mass: f32,
        family: SceneFamily,
        size: [f32; 3],
        y: f32,
        z: f32,
    ) -> (Hold, f32) {
        let [w, h, d] = size;
        let half = Vector::new(d / 2.0, w / 2.0, h / 2.0);
        let tool = Pose::from_parts(Vector::new(-d / 2.0, y, z), Rot3::IDENTITY);
        let hold = grip(family).seal(&tool, &Pose::IDENTITY, half);
        let weight = Vector::new(0.0, 0.0, -9.81 * mass);
        let at = tool.inverse() * Vector::ZERO;
        let load = hold.load(tool.rotation.inverse() * weight, at);
        (hold, load)
    }

    #[test]
    fn the_pad_holds_the_heaviest_carton_front_on_only_when_centred() {
        for size in [[0.4, 0.4, 0.6], [0.6, 0.4, 0.4], [0.4, 0.6, 0.4]] {
            let (hold, load) = front_pick(SceneFamily::MIXED, size, 0.0, 0.0);
            assert_eq!(hold.cups.len(), 16, "{size:?}");
            assert!(load < 1.0, "{size:?}: centred pad loaded {load}");
            // Half the pad over the side edge: 8 cups seal, too few for the lever.
            let (hold, load) = front_pick(SceneFamily::MIXED, size, size[0] / 2.0, 0.0);
            assert_eq!(hold.cups.len(), 8, "{size:?}");
            assert!(load > 1.0, "{size:?}: half-on pad loaded {load}");
        }
        // Fully on a 0.6 m face but 0.17 m beside the centre of mass: the twist wins.
        let (hold, load) = front_pick(SceneFamily::MIXED, [0.6, 0.4, 0.4], 0.17, 0.0);
        assert_eq!(hold.cups.len(), 16);
        assert!(load > 1.0, "off-centre pad loaded {load}");
    }

    #[test]
    fn two_rows_of_cups_peel_off_a_deep_carton_they_could_carry_along_the_face() {
        // A 0.15 m high face seals the 2 middle rows (8 cups: 236 N along the face). 12 kg
        // (118 N) 0.3 m behind them peels them off the lower row's rim.
        let size = [0.6, 0.15, 0.6];
        let (hold, load) = front_pick_of(12.0, SceneFamily::MIXED, size, 0.0, 0.0);
        assert_eq!(hold.cups.len(), 8);
        assert!(load > 1.0, "deep carton loaded {load}");
        let (_, load) = front_pick_of(4.0, SceneFamily::MIXED, size, 0.0, 0.0);
        assert!(load < 1.0, "4 kg loaded {load}");
    }

    #[test]
    fn the_peel_pivots_on_the_lip_the_moment_presses_into_the_face() {
        // Two cups high, one low; a carton tipping forward (moment along +y) lifts the
        // high ones off a pivot under the low one.
        let hold = Hold {
            cups: vec![[-0.03, 0.09], [0.03, 0.09], [0.0, 0.03]],
            cup_force: 10.0,
            friction: 0.5,
            cup_radius: 0.025,
        };
        let forward = hold.peel_capacity(Vector::new(0.0, 1.0, 0.0));
        assert!(
            (forward - 10.0 * (0.085 + 0.085 + 0.025)).abs() < 1e-4,
            "{forward}"
        );
        let backward = hold.peel_capacity(Vector::new(0.0, -1.0, 0.0));
        assert!(
            (backward - 10.0 * (0.025 + 0.025 + 0.085)).abs() < 1e-4,
            "{backward}"
        );
    }

    #[test]
    fn the_paper_cup_seals_on_any_touch_and_drops_the_heavy_carton() {
        let (hold, load) = front_pick(SceneFamily::PAPER, [0.4, 0.4, 0.6], 0.19, 0.0);
        assert_eq!(hold.cups.len(), 1);
        assert!(load > 1.0, "one cup loaded {load} by 23 kg");
        let cup = &EnvConfig::default().robot.tool.cup;
        assert_eq!(cup.cup_force(), 151.0);
    }

    #[test]
    fn a_small_face_seals_the_cups_over_it_and_a_tilted_pad_none() {
        // A 0.15 m square face: the 2 x 2 cups at +-0.03 m fit, the outer ones hang over.
        let (hold, _) = front_pick(SceneFamily::MIXED, [0.15, 0.15, 0.2], 0.0, 0.0);
        assert_eq!(hold.cups.len(), 4);
        let half = Vector::new(0.2, 0.2, 0.2);
        let grip = grip(SceneFamily::MIXED);
        for (pitch, sealed) in [(0.05, true), (0.5, false)] {
            let tool = Pose::from_parts(Vector::new(-0.2, 0.0, 0.0), Rot3::from_rotation_y(pitch));
            let hold = grip.seal(&tool, &Pose::IDENTITY, half);
            assert_eq!(!hold.is_empty(), sealed, "pitch {pitch}: {hold:?}");
        }
    }

    #[test]
    fn a_top_pick_holds_the_heaviest_carton_by_its_pull() {
        let half = Vector::new(0.3, 0.2, 0.2);
        let down = Rot3::from_rotation_y(std::f32::consts::FRAC_PI_2);
        let tool = Pose::from_parts(Vector::new(0.0, 0.0, 0.2), down);
        let hold = grip(SceneFamily::MESSY).seal(&tool, &Pose::IDENTITY, half);
        assert_eq!(hold.cups.len(), 16);
        let weight = tool.rotation.inverse() * Vector::new(0.0, 0.0, -9.81 * HEAVY);
        let at = tool.inverse() * Vector::ZERO;
        assert!(weight.x > 0.0, "the weight pulls the carton off the pad");
        let load = hold.load(weight, at);
        assert!(load < 1.0, "top pick loaded {load}");
        assert!(Hold::default().load(weight, at).is_infinite());
    }
}
