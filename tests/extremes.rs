//! The CI subset of the extremes matrix (`saltation check-extremes` runs all of it).

use saltation::extremes::{check, matrix, Expect};

#[test]
fn representative_extremes_end_bounded_or_with_a_diagnosis() {
    let subset = [
        "u*=0.15 (just above u*,ft)",
        "u*=1.5",
        "u*=0.1 (below u*,ft)",
        "d=50um",
        "d=1mm u*=1.5",
        "sd=300um",
        "phi=1e-8 u*=1.2",
        "dt=1e-2 d=50um",
        "euler dt=1e-2 d=50um",
        "coarse grid nz=16",
        "transient u*=1.2",
        "shallow domain lz=0.5",
        "les coarse 16x16x24",
    ];
    let all = matrix();
    assert!(all.len() >= 30, "the matrix has {} cases", all.len());
    let mut diagnosed = 0;
    for name in subset {
        let case = all
            .iter()
            .find(|c| c.name == name)
            .unwrap_or_else(|| panic!("no case {name}"));
        let v = check(case);
        assert!(v.pass, "{name}: {}", v.note);
        if case.expect == Expect::Diagnosis {
            assert!(
                v.note.contains("numerics.dt") && v.note.contains("exponential"),
                "{}",
                v.note
            );
            diagnosed += 1;
        } else {
            assert!(v.summary.is_some());
        }
    }
    assert_eq!(diagnosed, 1);
}
