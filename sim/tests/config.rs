//! The embedded configs are valid and bad values are clear errors.

use unload_sim::EnvConfig;
use unload_sim::config::{EpisodeConfig, RobotConfig, SceneConfig};

const SCENE: &str = include_str!("../../assets/scene.toml");
const ROBOT: &str = include_str!("../../assets/robot.toml");
const EPISODE: &str = include_str!("../../assets/episode.toml");

#[test]
fn embedded_configs_hold_the_spec_numbers() {
    let config = EnvConfig::default();
    config.validate().unwrap();
    assert_eq!(config.scene.parcel_count(), 42);
    assert_eq!(config.scene.family, unload_sim::SceneFamily::PAPER);
    assert_eq!(config.scene.parcel.mass, 0.5);
    assert_eq!(config.robot.joints.len(), 6);
    assert_eq!(config.robot.tool.offset, 0.13);
    assert_eq!(config.episode.lambda, 2.0);
}

#[test]
fn bad_values_are_errors_that_name_the_field() {
    let bad = SCENE.replace("mass = 0.5", "mass = -0.5");
    let error = format!("{:#}", SceneConfig::from_toml_str(&bad).unwrap_err());
    assert!(error.contains("parcel.mass"), "{error}");

    let bad = SCENE.replace("column_pitch = 0.252", "column_pitch = 0.2");
    let error = format!("{:#}", SceneConfig::from_toml_str(&bad).unwrap_err());
    assert!(error.contains("column_pitch"), "{error}");

    let bad = ROBOT.replace("lower = -2.182", "lower = 2.5");
    let error = format!("{:#}", RobotConfig::from_toml_str(&bad).unwrap_err());
    assert!(error.contains("A5"), "{error}");

    let bad = EPISODE.replace("reward = \"vertical\"", "reward = \"height\"");
    let error = format!("{:#}", EpisodeConfig::from_toml_str(&bad).unwrap_err());
    assert!(
        error.contains("reward") || error.contains("height"),
        "{error}"
    );

    let bad = EPISODE.replace("lambda = 2.0", "lambda = 2.0\nlambada = 1");
    let error = format!("{:#}", EpisodeConfig::from_toml_str(&bad).unwrap_err());
    assert!(error.contains("lambada"), "{error}");

    let error = format!(
        "{:#}",
        SceneConfig::load(std::path::Path::new("/nonexistent/scene.toml")).unwrap_err()
    );
    assert!(error.contains("/nonexistent/scene.toml"), "{error}");
}

#[test]
fn rewards_and_policies_parse_by_name_and_a_bad_name_lists_the_good_ones() {
    use unload_sim::{PolicyKind, RewardKind};
    assert_eq!("binary".parse::<RewardKind>().unwrap(), RewardKind::Binary);
    assert_eq!(
        "vertical".parse::<RewardKind>().unwrap(),
        RewardKind::Vertical
    );
    let error = "height".parse::<RewardKind>().unwrap_err().to_string();
    assert!(
        error.contains("\"binary\"") && error.contains("\"vertical\""),
        "{error}"
    );
    assert_eq!(
        "random-safe".parse::<PolicyKind>().unwrap(),
        PolicyKind::RANDOM_SAFE
    );
    let error = "greedy".parse::<PolicyKind>().unwrap_err().to_string();
    assert!(error.contains("random-safe"), "{error}");
}

#[test]
fn bad_pads_are_errors_that_name_the_key_and_the_fix() {
    let pad = ROBOT.find("[tool.pad]").unwrap();
    let (head, tail) = ROBOT.split_at(pad);
    for (from, to, expected) in [
        ("size = [0.24, 0.24]", "size = [0.2, 0.24]", "does not fit"),
        ("\nvacuum = 60.0\n", "\nvacuum = 0.0\n", "tool.pad.vacuum"),
        (
            "\nvacuum = 60.0\n",
            "\nvacuum = -20.0\n",
            "pressure difference",
        ),
        ("\nvacuum = 60.0\n", "\nvacuum = 120.0\n", "atmosphere"),
        ("cups = [\n", "cups = [\n    [0.0, 0.0],\n", "overlap"),
        (
            "safety_factor = 2.0",
            "safety_factor = 0.5",
            "tool.pad.safety_factor",
        ),
        ("seal = \"rim\"", "seal = \"glue\"", "seal"),
    ] {
        assert!(tail.contains(from), "{from}");
        let bad = format!("{head}{}", tail.replacen(from, to, 1));
        let error = format!("{:#}", RobotConfig::from_toml_str(&bad).unwrap_err());
        assert!(error.contains(expected), "{to}: {error}");
    }
    let bad = format!(
        "{head}{}",
        tail.replacen("cups = [\n", "cups = [\n    [0.5, 0.0],\n", 1)
    );
    let error = format!("{:#}", RobotConfig::from_toml_str(&bad).unwrap_err());
    assert!(
        error.contains("tool.pad.cups[0]") && error.contains("enlarge tool.pad.size"),
        "{error}"
    );
}
