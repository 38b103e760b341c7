//! The per-env presets: an env gets the same settings whatever it is called by (short name in any
//! case, registry id), and the settings that differ per env reach the envs they are for.

use rlbook::env::EnvId;
use rlbook::mbrl::dyna_continuous::DynaModel;
use rlbook::mbrl::env_model::ModelClass;
use rlbook::presets;

/// Every preset on `name`, as text, with the env field (which records the name as given)
/// cleared.
fn all_presets(name: &str) -> Vec<String> {
    let unnamed = |mut c: rlbook::pg::reinforce::ReinforceConfig| {
        c.env.clear();
        format!("{c:?}")
    };
    let mut ppo = presets::ppo(name);
    ppo.env.clear();
    let mut out = vec![
        format!("{ppo:?}"),
        unnamed(presets::reinforce(name)),
        unnamed(presets::vanilla_pg(name)),
        unnamed(presets::npg(name)),
        unnamed(presets::trpo_chapter3(name)),
        unnamed(presets::trpo(name)),
        unnamed(presets::dyna_planner(name)),
    ];
    for model in [
        DynaModel::True,
        DynaModel::Learned(ModelClass::Linear),
        DynaModel::Learned(ModelClass::Mlp),
    ] {
        let mut dyna = presets::dyna(name, model);
        dyna.env.clear();
        dyna.planner.env.clear();
        out.push(format!("{dyna:?}"));
    }
    out
}

#[test]
fn a_short_name_its_id_and_its_capitals_get_the_same_presets() {
    for id in EnvId::ALL {
        let by_name = all_presets(id.name());
        assert_eq!(by_name, all_presets(&id.to_string()), "{id}");
        assert_eq!(by_name, all_presets(&id.name().to_uppercase()), "{id}");
    }
}

#[test]
fn a_preset_keeps_the_name_it_was_given() {
    for id in EnvId::ALL {
        for name in [id.name().to_string(), id.to_string()] {
            let trpo = presets::trpo(&name);
            assert_eq!(trpo.env, name);
            assert_eq!(presets::dyna(&name, DynaModel::True).planner.env, name);
        }
    }
    // PPO's Pendulum-v1 settings are `PpoConfig::pendulum()` whole, its env name included.
    assert_eq!(presets::ppo("Pendulum-v1").env, "pendulum");
    assert_eq!(presets::ppo("RapierPendulum-v0").env, "RapierPendulum-v0");
}

#[test]
fn the_envs_that_differ_get_their_own_settings_and_unknown_names_the_defaults() {
    let generic = all_presets("no-such-env");
    let differs: Vec<EnvId> = EnvId::ALL
        .into_iter()
        .filter(|id| all_presets(id.name()) != generic)
        .collect();
    assert_eq!(
        differs,
        [
            EnvId::Pendulum,
            EnvId::RapierCartPole,
            EnvId::RapierCartPoleContinuous,
            EnvId::RapierPendulum,
            EnvId::RapierAcrobot,
            EnvId::RapierReacher,
            EnvId::RapierHopper,
        ]
    );
    // The pendulums share chapter 3's γ = 0.9 and δ = 0.02; the robots' TRPO has GAE(0.97).
    for env in ["pendulum", "robot-pendulum"] {
        assert_eq!(presets::trpo_chapter3(env).gamma, 0.9);
    }
    assert_eq!(presets::trpo_chapter3("cartpole").gamma, 0.99);
    assert_eq!(presets::trpo("robot-acrobot").gae_lambda, Some(0.97));
    assert_eq!(presets::trpo("acrobot").gae_lambda, None);
    assert_eq!(presets::ppo("robot-hopper").gamma, 0.995);
    assert_eq!(presets::ppo("RapierCartPole-v0").ent_coef, 0.0);
}
