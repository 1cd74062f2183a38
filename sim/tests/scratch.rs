use unload_sim::*;
use unload_sim::policy::ScriptedPolicy;
use unload_sim::policy::Policy;

#[test]
fn explore_episode() {
    let config = EnvConfig::default();
    let mut env = UnloadEnv::new(config.clone()).unwrap();
    let mut policy = ScriptedPolicy::new(config.episode.scripted.clone());
    let t0 = std::time::Instant::now();
    let mut obs = env.reset(1);
    let mut last = env.scene().unwrap().steps();
    println!("reset steps {last}");
    loop {
        let r = env.step(policy.act(&obs)).unwrap();
        let st = env.scene().unwrap().steps();
        let i = &r.info;
        println!("t{} a({},{}) p[{:.3},{:.3},{:.3}] ws{} ok{} rem{} dist{} fall{} {:?} steps {}", i.t, i.action.u, i.action.v, i.pick_point[0], i.pick_point[1], i.pick_point[2], i.in_workspace, i.success, i.removed, i.disturbed, i.fallen_out, i.failure, st - last);
        last = st;
        obs = r.observation;
        if r.done { break; }
    }
    println!("{:?} {:?} {:?}", env.summary(), t0.elapsed(), env.timings());
}
