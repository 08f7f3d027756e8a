use nalgebra::{SMatrix, Vector2};

use super::jcbb::joint_d2_dense;
use super::*;

mod exhaustive;

/// Agreement of two computations of one `d²` (incremental against from-scratch Cholesky, or
/// a closed form): both are a few dozen flops on O(1..1e3) numbers.
const D2_TOL: f64 = 1e-9;

/// A map for the tests: candidates, and cross-covariances by key pair.
#[derive(Default)]
struct Map {
    candidates: Vec<Candidate>,
    cross: Vec<((MapKey, MapKey), CornerCovariance)>,
}

impl MapPredictor for Map {
    fn candidates(&self) -> Vec<Candidate> {
        self.candidates.clone()
    }

    fn cross_covariance(&self, a: MapKey, b: MapKey) -> Option<SMatrix<f64, 8, 8>> {
        self.cross.iter().find_map(|&(pair, c)| {
            if pair == (a, b) {
                Some(c)
            } else if pair == (b, a) {
                Some(c.transpose())
            } else {
                None
            }
        })
    }
}

/// A 40 px square tag around `centre`, library order.
fn square(centre: Vector2<f64>) -> [Vector2<f64>; 4] {
    let h = 20.0;
    [
        centre + Vector2::new(-h, h),
        centre + Vector2::new(h, h),
        centre + Vector2::new(h, -h),
        centre + Vector2::new(-h, -h),
    ]
}

fn unstack(v: &CornerVector) -> [Vector2<f64>; 4] {
    std::array::from_fn(|c| Vector2::new(v[2 * c], v[2 * c + 1]))
}

fn shifted(corners: &[Vector2<f64>; 4], by: &CornerVector) -> [Vector2<f64>; 4] {
    unstack(&(stack_corners(corners) + by))
}

fn candidate(
    key: u32,
    tag_id: u32,
    predicted: [Vector2<f64>; 4],
    p: CornerCovariance,
) -> Candidate {
    Candidate {
        key: MapKey(key),
        tag_id,
        predicted,
        covariance: p,
    }
}

/// The landmark with key `k`.
fn existing(k: u32) -> Target {
    Target::Existing(MapKey(k))
}

fn targets(decisions: &[Decision]) -> Vec<Target> {
    decisions.iter().map(|d| d.target).collect()
}

fn run(method: Method, observed: &[Observed], map: &Map, sigma: f64) -> Vec<Target> {
    targets(&associate(
        method,
        observed,
        map,
        sigma,
        &AssociationConfig::default(),
    ))
}

/// The joint `d²` of pairing detection `i` with key `assignment[i]`, from scratch.
fn joint_d2(observed: &[Observed], map: &Map, sigma: f64, assignment: &[u32]) -> f64 {
    let config = AssociationConfig {
        gate_probability: 1.0 - 1e-15,
        ..AssociationConfig::default()
    };
    let problem = Problem::new(
        observed,
        sorted_candidates(map.candidates()),
        sigma,
        &config,
    );
    let pairings: Vec<Pairing> = assignment
        .iter()
        .enumerate()
        .map(|(i, key)| {
            *problem.compatible[i]
                .iter()
                .find(|p| problem.gated[p.candidate].candidate.key == MapKey(*key))
                .expect("pairing passes the loose gate")
        })
        .collect();
    joint_d2_dense(&problem, map, &pairings).expect("positive definite")
}

/// The individual `d²` of detection `i` against candidate `key`.
fn individual_d2(observed: &[Observed], map: &Map, sigma: f64, i: usize, key: u32) -> f64 {
    joint_d2(&observed[i..=i], map, sigma, &[key])
}

/// Two detections of tag id 5, two landmarks with id 5, block-diagonal `S = I` (σ = 1, P = 0).
/// Innovations: `ν(A, L1) = a`, `ν(A, L2) = a - t e₀`, `ν(B, L1) = b`, `ν(B, L2) = b - t e₀`
/// with `t = 4`, `a = (15/8, √(14 - (15/8)²), 0, …)`, `b = (3/2, √(15 - (3/2)²), 0, …)`, so
/// `d²` = 14, 15, 15, 19: each detection is individually compatible with both landmarks (all ≤
/// 20.09); greedy `nn` takes the smallest, A–L1 (14), leaving B–L2 (19): jointly 33 > χ²₁₆ =
/// 32.00, incompatible; A–L2 + B–L1 = 30 passes, and it is the truth.
#[test]
fn nn_takes_the_wrong_landmark_where_jcbb_takes_the_right_one() {
    let t = 4.0;
    let l1 = square(Vector2::new(300.0, 200.0));
    let l2 = shifted(&l1, &(CornerVector::x() * t));
    let mut a = CornerVector::zeros();
    a[0] = 15.0 / 8.0;
    a[1] = (14.0 - a[0] * a[0]).sqrt();
    let mut b = CornerVector::zeros();
    b[0] = 1.5;
    b[1] = (15.0 - b[0] * b[0]).sqrt();
    let map = Map {
        candidates: vec![
            candidate(1, 5, l1, CornerCovariance::zeros()),
            candidate(2, 5, l2, CornerCovariance::zeros()),
        ],
        ..Map::default()
    };
    let observed = [
        Observed {
            tag_id: 5,
            corners: shifted(&l1, &a),
        },
        Observed {
            tag_id: 5,
            corners: shifted(&l1, &b),
        },
    ];
    let sigma = 1.0;
    for (i, key, expected) in [(0, 1, 14.0), (0, 2, 15.0), (1, 1, 15.0), (1, 2, 19.0)] {
        let d2 = individual_d2(&observed, &map, sigma, i, key);
        assert!((d2 - expected).abs() < D2_TOL, "d²({i}, {key}) = {d2}");
        assert!(d2 <= CHI2_8DOF_99, "individually compatible");
    }
    let gate_2 = corner_gate(0.99, 2);
    assert!(joint_d2(&observed, &map, sigma, &[1, 2]) > gate_2);
    assert!(joint_d2(&observed, &map, sigma, &[2, 1]) <= gate_2);

    let nn = run(Method::Nn, &observed, &map, sigma);
    assert_eq!(nn, [existing(1), existing(2)], "nn: greedy");
    let jcbb = associate_detailed(
        Method::Jcbb,
        &observed,
        &map,
        sigma,
        &AssociationConfig::default(),
    );
    assert_eq!(targets(&jcbb.decisions), [existing(2), existing(1)]);
    assert!((jcbb.joint_d2 - 30.0).abs() < D2_TOL);
    assert!((jcbb.decisions[0].score - 15.0).abs() < D2_TOL);
    assert!(!jcbb.fell_back_to_nn);
}

/// The classic case: the robot pose error shifts every prediction alike. Two landmarks with
/// id 5, 20 px apart; their predictions share a common image shift of σ_s = 10 px per axis
/// (`P = σ_s² E Eᵀ`, the same as the cross-covariance), σ = 1 px. The true shift is +15 px in
/// x, so A (truly L1) sits 5 px left of L2's prediction. Individually (`d² = |ν|² / (4 σ_s² +
/// σ²)` along a common shift): A–L1 900/401, A–L2 100/401, B–L2 900/401, B–L1 4900/401, all
/// compatible; `nn` takes A–L2 and is left with B–L1, both wrong. Jointly with the cross terms,
/// the right pairing's innovations agree (d² = 1800/801), the crossed one's differ by 40 px
/// per corner (d² > 3000).
#[test]
fn jcbb_uses_the_shared_shift_that_nn_cannot_see() {
    let sigma_shift = 10.0;
    let mut e = SMatrix::<f64, 8, 2>::zeros();
    for c in 0..4 {
        e[(2 * c, 0)] = 1.0;
        e[(2 * c + 1, 1)] = 1.0;
    }
    let p = e * e.transpose() * sigma_shift * sigma_shift;
    let shift_x = |px: f64| e.column(0) * px;
    let l1 = square(Vector2::new(300.0, 200.0));
    let l2 = shifted(&l1, &shift_x(20.0));
    let candidates = vec![candidate(1, 5, l1, p), candidate(2, 5, l2, p)];
    let correlated = Map {
        candidates: candidates.clone(),
        cross: vec![((MapKey(1), MapKey(2)), p)],
    };
    let independent = Map {
        candidates,
        ..Map::default()
    };
    let observed = [
        Observed {
            tag_id: 5,
            corners: shifted(&l1, &shift_x(15.0)),
        },
        Observed {
            tag_id: 5,
            corners: shifted(&l2, &shift_x(15.0)),
        },
    ];
    let sigma = 1.0;
    for (i, key, expected) in [
        (0, 1, 900.0 / 401.0),
        (0, 2, 100.0 / 401.0),
        (1, 2, 900.0 / 401.0),
        (1, 1, 4900.0 / 401.0),
    ] {
        let d2 = individual_d2(&observed, &correlated, sigma, i, key);
        assert!((d2 - expected).abs() < D2_TOL, "d²({i}, {key}) = {d2}");
        assert!(d2 <= CHI2_8DOF_99);
    }
    let right = joint_d2(&observed, &correlated, sigma, &[1, 2]);
    assert!((right - 1800.0 / 801.0).abs() < D2_TOL, "{right}");
    assert!(joint_d2(&observed, &correlated, sigma, &[2, 1]) > 3000.0);

    assert_eq!(
        run(Method::Nn, &observed, &correlated, sigma),
        [existing(2), existing(1)]
    );
    let truth = [existing(1), existing(2)];
    let with_cross = associate_detailed(
        Method::Jcbb,
        &observed,
        &correlated,
        sigma,
        &AssociationConfig::default(),
    );
    assert_eq!(targets(&with_cross.decisions), truth);
    assert!((with_cross.joint_d2 - right).abs() < D2_TOL);
    // Block-diagonal S: both assignments pass the joint gate (4.49 and 12.47 < 32.0), and the
    // smaller joint d² is still the right one.
    assert_eq!(run(Method::Jcbb, &observed, &independent, sigma), truth);
}

#[test]
fn id_trusts_a_reused_id_that_geometry_rules_out() {
    let here = square(Vector2::new(320.0, 240.0));
    let far = square(Vector2::new(100.0, 60.0));
    let p = CornerCovariance::identity() * 4.0;
    // Key 1 carries id 5 too but is predicted 280 px away; key 2 is the tag seen.
    let map = Map {
        candidates: vec![candidate(2, 5, here, p), candidate(1, 5, far, p)],
        ..Map::default()
    };
    let seen = [Observed {
        tag_id: 5,
        corners: shifted(&here, &CornerVector::repeat(0.3)),
    }];
    assert_eq!(run(Method::Id, &seen, &map, 0.5), [existing(1)]);
    assert_eq!(run(Method::Nn, &seen, &map, 0.5), [existing(2)]);
    assert_eq!(run(Method::Jcbb, &seen, &map, 0.5), [existing(2)]);
    // Only the far one mapped: the detection is a second physical tag with id 5.
    let map = Map {
        candidates: vec![candidate(1, 5, far, p)],
        ..Map::default()
    };
    assert_eq!(run(Method::Id, &seen, &map, 0.5), [existing(1)]);
    for method in [Method::Nn, Method::Jcbb] {
        let d = associate(method, &seen, &map, 0.5, &AssociationConfig::default());
        assert_eq!(d[0].target, Target::New, "{method}");
        assert_eq!(d[0].score, 0.0);
    }
}

/// `S = I` (σ = 1, P = 0), so `d² = |ν|²`.
#[test]
fn gate_accepts_rejects_or_calls_it_new() {
    let here = square(Vector2::new(320.0, 240.0));
    let map = Map {
        candidates: vec![candidate(3, 7, here, CornerCovariance::zeros())],
        ..Map::default()
    };
    let config = AssociationConfig::default();
    assert!((config.gate() - CHI2_8DOF_99).abs() < 1e-12);
    assert!((config.new_landmark_threshold() - CHI2_8DOF_999999).abs() < 1e-9);
    // (d², expected target under nn and jcbb)
    for (d2, expected) in [
        (10.0, existing(3)),
        (20.0, existing(3)),
        (21.0, Target::Reject),
        (42.0, Target::Reject),
        (43.0, Target::New),
        (1e6, Target::New),
    ] {
        let seen = [Observed {
            tag_id: 7,
            corners: shifted(
                &here,
                &(CornerVector::repeat(1.0).normalize() * f64::sqrt(d2)),
            ),
        }];
        for method in [Method::Nn, Method::Jcbb] {
            let [decision] = associate(method, &seen, &map, 1.0, &config)[..] else {
                panic!("one decision")
            };
            assert_eq!(decision.target, expected, "{method} at d² = {d2}");
            let score = if expected == Target::New { 0.0 } else { d2 };
            assert!((decision.score - score).abs() < 1e-6 * d2, "{decision:?}");
        }
        assert_eq!(run(Method::Id, &seen, &map, 1.0), [existing(3)]);
    }
}

#[test]
fn no_candidate_means_new() {
    let seen = [
        Observed {
            tag_id: 4,
            corners: square(Vector2::new(100.0, 100.0)),
        },
        Observed {
            tag_id: 9,
            corners: square(Vector2::new(400.0, 300.0)),
        },
    ];
    let other_ids = Map {
        candidates: vec![candidate(
            0,
            5,
            square(Vector2::new(100.0, 100.0)),
            CornerCovariance::identity(),
        )],
        ..Map::default()
    };
    for map in [Map::default(), other_ids] {
        for method in Method::ALL {
            let d = associate(method, &seen, &map, 0.5, &AssociationConfig::default());
            assert_eq!(targets(&d), [Target::New, Target::New], "{method}");
            assert!(d.iter().all(|d| d.score == 0.0));
            assert_eq!(d.iter().map(|d| d.detection).collect::<Vec<_>>(), [0, 1]);
        }
    }
    for method in Method::ALL {
        assert!(
            associate(
                method,
                &[],
                &Map::default(),
                0.5,
                &AssociationConfig::default()
            )
            .is_empty()
        );
    }
}

#[test]
fn one_landmark_is_taken_once_and_the_runner_up_rejected() {
    let here = square(Vector2::new(320.0, 240.0));
    let map = Map {
        candidates: vec![candidate(8, 2, here, CornerCovariance::identity() * 3.0)],
        ..Map::default()
    };
    let seen = [
        Observed {
            tag_id: 2,
            corners: shifted(&here, &CornerVector::repeat(1.0)),
        },
        Observed {
            tag_id: 2,
            corners: shifted(&here, &CornerVector::repeat(0.5)),
        },
    ];
    for method in [Method::Nn, Method::Jcbb] {
        assert_eq!(
            run(method, &seen, &map, 1.0),
            [Target::Reject, existing(8)],
            "{method}"
        );
    }
    // The naive baseline gives both detections the landmark.
    assert_eq!(
        run(Method::Id, &seen, &map, 1.0),
        [existing(8), existing(8)]
    );
}

#[test]
fn decisions_do_not_depend_on_candidate_order_and_ties_go_to_the_smaller_key() {
    let here = square(Vector2::new(320.0, 240.0));
    let p = CornerCovariance::identity() * 2.0;
    let mut candidates = vec![
        candidate(9, 1, here, p),
        candidate(3, 1, here, p),
        candidate(5, 2, square(Vector2::new(200.0, 240.0)), p),
        candidate(4, 1, square(Vector2::new(500.0, 100.0)), p),
    ];
    let seen = [
        Observed {
            tag_id: 1,
            corners: shifted(&here, &CornerVector::repeat(0.2)),
        },
        Observed {
            tag_id: 2,
            corners: square(Vector2::new(201.0, 240.0)),
        },
    ];
    let mut reference = None;
    for rotation in 0..candidates.len() {
        candidates.rotate_left(1);
        let map = Map {
            candidates: candidates.clone(),
            ..Map::default()
        };
        let all: Vec<Vec<Decision>> = Method::ALL
            .iter()
            .map(|&m| associate(m, &seen, &map, 0.5, &AssociationConfig::default()))
            .collect();
        for decisions in &all {
            assert_eq!(
                targets(decisions),
                [existing(3), existing(5)],
                "rotation {rotation}"
            );
        }
        match &reference {
            None => reference = Some(all),
            Some(r) => assert_eq!(r, &all, "rotation {rotation}"),
        }
    }
    // A duplicated key keeps its first occurrence.
    let map = Map {
        candidates: vec![
            candidate(3, 1, square(Vector2::new(10.0, 10.0)), p),
            candidate(3, 1, here, p),
        ],
        ..Map::default()
    };
    assert_eq!(run(Method::Nn, &seen[..1], &map, 0.5), [Target::New]);
}

#[test]
fn node_cap_falls_back_to_nn() {
    // Five detections and five landmarks of one id, all at the same place: every one of the
    // 5! complete assignments ties, so bounding cannot cut them.
    let base = square(Vector2::new(320.0, 240.0));
    let p = CornerCovariance::identity() * 4.0;
    let map = Map {
        candidates: (0..5).map(|k| candidate(k, 1, base, p)).collect(),
        ..Map::default()
    };
    let seen = vec![
        Observed {
            tag_id: 1,
            corners: shifted(&base, &CornerVector::repeat(0.5)),
        };
        5
    ];
    let full = associate_detailed(
        Method::Jcbb,
        &seen,
        &map,
        1.0,
        &AssociationConfig::default(),
    );
    assert!(!full.fell_back_to_nn);
    assert!(full.jcbb_nodes > 120, "{}", full.jcbb_nodes);
    assert_eq!(
        targets(&full.decisions),
        (0..5).map(existing).collect::<Vec<_>>()
    );
    let capped_config = AssociationConfig {
        max_nodes: 10,
        ..AssociationConfig::default()
    };
    let capped = associate_detailed(Method::Jcbb, &seen, &map, 1.0, &capped_config);
    assert!(capped.fell_back_to_nn);
    assert_eq!(capped.jcbb_nodes, 11);
    assert_eq!(
        capped.decisions,
        associate(Method::Nn, &seen, &map, 1.0, &capped_config)
    );
}

#[test]
fn unevaluable_inputs_are_rejected_not_new() {
    let here = square(Vector2::new(320.0, 240.0));
    let mut broken = CornerCovariance::identity();
    broken[(0, 0)] = -100.0;
    let map = Map {
        candidates: vec![candidate(1, 6, here, broken)],
        ..Map::default()
    };
    let seen = [Observed {
        tag_id: 6,
        corners: here,
    }];
    let mut nan = here;
    nan[2].x = f64::NAN;
    let nan_seen = [Observed {
        tag_id: 6,
        corners: nan,
    }];
    for method in [Method::Nn, Method::Jcbb] {
        for observed in [&seen, &nan_seen] {
            let d = associate(method, observed, &map, 1.0, &AssociationConfig::default());
            assert_eq!(d[0].target, Target::Reject);
            assert!(!d[0].score.is_nan());
        }
    }
}

#[test]
fn method_names_round_trip() {
    for method in Method::ALL {
        let name = method.to_string();
        assert_eq!(name.parse::<Method>().expect("known"), method);
        let json = serde_json::to_string(&method).expect("serialises");
        assert_eq!(json, format!("\"{name}\""));
        assert_eq!(
            serde_json::from_str::<Method>(&json).expect("parses"),
            method
        );
    }
    assert_eq!(
        Method::ALL.map(Method::as_str),
        ["id", "nn", "jcbb"],
        "the names in associations.csv"
    );
    assert!(matches!(
        "JCBB".parse::<Method>(),
        Err(FrontendError::InvalidConfig(_))
    ));
}

#[test]
fn config_defaults_and_validation() {
    let config: AssociationConfig = serde_json::from_str("{}").expect("defaults");
    assert_eq!(config, AssociationConfig::default());
    config.validate().expect("defaults are valid");
    assert!(serde_json::from_str::<AssociationConfig>(r#"{"gate": 1}"#).is_err());
    for bad in [
        AssociationConfig {
            gate_probability: 1.0,
            ..config.clone()
        },
        AssociationConfig {
            gate_probability: f64::NAN,
            ..config.clone()
        },
        AssociationConfig {
            new_landmark_probability: 0.9,
            ..config.clone()
        },
        AssociationConfig {
            max_nodes: 0,
            ..config
        },
    ] {
        assert!(
            matches!(bad.validate(), Err(FrontendError::InvalidConfig(_))),
            "{bad:?}"
        );
    }
}
