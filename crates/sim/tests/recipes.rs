//! The bundled recipes keep the three sets apart: every recipe says which set it renders, no
//! train or validation recipe renders a world (scene kind and seed) or uses a rig seed of a
//! test recipe, and no train and validation recipe share a world.
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use unicalib_sim::dataset::{Recipe, Split};

fn recipes() -> Vec<(String, Recipe)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../recipes");
    let mut out: Vec<(String, Recipe)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            (name, Recipe::load(&p).unwrap())
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    assert!(
        out.len() >= 10,
        "found {} recipes in {}",
        out.len(),
        dir.display()
    );
    out
}

/// Who renders which world, by set.
type Users = BTreeMap<(String, u64), BTreeSet<String>>;

fn check(recipes: &[(String, Recipe)]) -> Result<(), String> {
    let mut worlds: BTreeMap<Split, Users> = BTreeMap::new();
    let mut rigs: BTreeMap<Split, BTreeMap<u64, BTreeSet<String>>> = BTreeMap::new();
    for (name, r) in recipes {
        let split = r.split.ok_or(format!("{name} says no split"))?;
        for s in &r.sequences {
            let users = worlds.entry(split).or_default();
            users
                .entry((s.kind.clone(), s.seed))
                .or_default()
                .insert(name.clone());
        }
        rigs.entry(split)
            .or_default()
            .entry(r.rig.seed)
            .or_default()
            .insert(name.clone());
    }
    let empty = BTreeMap::new();
    let test_worlds = worlds.get(&Split::Test).unwrap_or(&empty);
    for other in [Split::Train, Split::Validation] {
        for (world, users) in worlds.get(&other).unwrap_or(&empty) {
            if let Some(t) = test_worlds.get(world) {
                return Err(format!(
                    "{users:?} ({other:?}) render the test world {world:?} of {t:?}"
                ));
            }
        }
        for (seed, users) in rigs.get(&other).into_iter().flatten() {
            if let Some(t) = rigs.get(&Split::Test).and_then(|r| r.get(seed)) {
                return Err(format!(
                    "{users:?} ({other:?}) use the test rig seed {seed} of {t:?}"
                ));
            }
        }
    }
    let val = worlds.get(&Split::Validation).unwrap_or(&empty);
    for (world, users) in worlds.get(&Split::Train).unwrap_or(&empty) {
        if let Some(v) = val.get(world) {
            return Err(format!(
                "{users:?} (train) render the validation world {world:?} of {v:?}"
            ));
        }
    }
    Ok(())
}

#[test]
fn no_train_or_validation_recipe_reuses_a_test_world_or_rig() {
    check(&recipes()).unwrap();
}

#[test]
fn a_recipe_that_reuses_a_test_world_or_rig_is_caught() {
    let all = recipes();
    let test = all
        .iter()
        .find(|(n, _)| n == "test.toml")
        .unwrap()
        .1
        .clone();
    let mut leak = all.iter().find(|(n, _)| n == "val.toml").unwrap().1.clone();
    leak.sequences[0].seed = test.sequences[0].seed;
    leak.sequences[0].kind = test.sequences[0].kind.clone();
    let mut with = all.clone();
    with.push(("leak.toml".into(), leak.clone()));
    assert!(check(&with).unwrap_err().contains("test world"));
    // The test set's rig with fresh worlds.
    let mut rig = all
        .iter()
        .find(|(n, _)| n == "train.toml")
        .unwrap()
        .1
        .clone();
    rig.rig.seed = test.rig.seed;
    for s in &mut rig.sequences {
        s.seed += 10_000;
    }
    let mut with = all.clone();
    with.push(("rig.toml".into(), rig));
    assert!(check(&with).unwrap_err().contains("test rig seed"));
    // A recipe without a split.
    leak.split = None;
    leak.sequences[0].seed = 10_000;
    let mut with = all;
    with.push(("nosplit.toml".into(), leak));
    assert!(check(&with).unwrap_err().contains("says no split"));
}
