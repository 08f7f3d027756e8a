//! Correspondence and alignment between two landmark maps whose tag ids repeat.
//!
//! Both maps are gravity-aligned (roll and pitch are observable from the IMU) and their z is
//! absolute (depth sensor), so two map frames differ by a 4-DOF transform: translation
//! `[tx, ty, tz]` and yaw ψ about +z, `p_a = Rz(ψ) p_b + t`.
//!
//! Tag ids are evidence, not proof. [`align`] takes every pair of points with equal ids as a
//! candidate, and runs RANSAC over triples of candidates: the first candidate is drawn at random,
//! the second and third among candidates whose distances to the earlier ones agree in both maps
//! (distances are invariant under the transform; agreement is gated by their variance). Each
//! triple gives a transform by weighted 4-DOF Umeyama (yaw by 2-D Procrustes on x, y); its
//! inliers are the candidates with Mahalanobis
//! `d² = rᵀ (Σ_a + R Σ_b Rᵀ + σ_extra² I)⁻¹ r < gate`, `r = p_a − T p_b`, made one-to-one
//! greedily by `d²`. The hypothesis with most inliers (ties: lower total `d²`) is refined by
//! Gauss–Newton on its inliers, inliers are re-selected, and the 4×4 covariance of
//! `[tx, ty, tz, ψ]` is the inverse of the final normal matrix `Σᵢ Jᵢᵀ Sᵢ⁻¹ Jᵢ` with
//! `Sᵢ = Σ_a + R Σ_b Rᵀ`, the maps' own covariances: `σ_extra` widens the gates and weights the
//! fit, and is left out of the stated covariance (with it, the alignment claimed 4–20 cm and
//! 1.3° on `demo` where its error was a centimetre, and robots in the team frame were
//! underconfident by 3–8×). Last, negative
//! evidence: an alignment that puts more of b's tags where a mapped a different tag
//! ([`conflicts`]) than it has inliers is rejected (a coincidence of a few reused ids: on
//! team-8's first 500 s, 4 inliers at 174° against 13 conflicts, where every true alignment
//! had none). Then three tests that a repeating pattern cannot pass: pairwise consistency
//! (PCM: only the maximum clique of matches that agree pairwise on their relative geometry is
//! kept, [`max_consistent`]), an ambiguity ratio against RANSAC's distinct hypotheses
//! ([`ambiguous`]), and the expected number of such alignments between unrelated maps given
//! their id reuse ([`chance_alignments`], at most `max_chance`).
//!
//! What is approximated: the points of one map are treated as independent (a SLAM map's
//! landmarks are correlated through the robot's pose; `extra_sigma_m` absorbs part of that), and
//! `Sᵢ` is evaluated at the current rotation rather than differentiated.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Matrix3x4, Matrix4, UnitQuaternion, Vector3, Vector4};
use nekton_geom::chi2::{CHI2_2DOF_99, CHI2_3DOF_99};
use nekton_geom::{MapKey, Pose};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One landmark of a map, as the aligner sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPoint {
    /// The map's landmark key.
    pub key: MapKey,
    /// Tag id (may repeat within a map).
    pub tag_id: u32,
    /// Position in the map's frame, metres.
    pub position: Vector3<f64>,
    /// Position covariance, m², SPD.
    pub covariance: Matrix3<f64>,
}

/// Settings of [`align`] and [`match_known`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignConfig {
    /// Fewest one-to-one inliers for an alignment.
    pub min_inliers: usize,
    /// RANSAC hypotheses to draw.
    pub ransac_iterations: usize,
    /// Gate on the Mahalanobis d² of a match (3 DOF); default [`CHI2_3DOF_99`] = χ²₃(0.99).
    pub chi2_gate: f64,
    /// Seed of the RANSAC sampler.
    pub seed: u64,
    /// Isotropic standard deviation added to every point for unmodelled error, metres.
    pub extra_sigma_m: f64,
    /// Negative evidence ([`conflicts`]): a source point the alignment puts within this
    /// distance of a landmark of the other map with a different tag id, and of none with its
    /// own, conflicts with it; an alignment with more conflicts than inliers is rejected.
    /// Metres; below half the tags' spacing, so a true alignment with errors under that
    /// spacing has none.
    pub conflict_radius_m: f64,
    /// Negative evidence of another kind ([`Verdict::misses`]): a source point the alignment
    /// puts where the other robot looked, with no landmark of its map within this distance, is
    /// a miss. Metres; wider than the conflict radius, since over a long mission drift moves a
    /// true link's far landmarks by tens of centimetres (on `team-8` at 0.3 m the misses
    /// revoked a true link), and under the tags' usual spacing, so that a false transform's
    /// points still fall apart from the map.
    pub miss_radius_m: f64,
    /// An alignment is refused when a distinct hypothesis (another transform) has, beyond the
    /// three matches every hypothesis starts from, at least this fraction of its support
    /// beyond three: the pattern repeats, and more of the maps must tell which is right.
    pub ambiguity_ratio: f64,
    /// Most expected alignments as strong as the one found among unrelated maps
    /// ([`chance_alignments`]): above it the matches are what the maps' id reuse gives by
    /// chance (a grid with few ids), and the alignment waits for more of the maps. Default
    /// 0.1, between the measured false (≥ 7.4) and true (≤ 0.015) alignments.
    pub max_chance: f64,
}

impl Default for AlignConfig {
    fn default() -> Self {
        Self {
            min_inliers: 4,
            ransac_iterations: 300,
            chi2_gate: CHI2_3DOF_99,
            seed: 0,
            extra_sigma_m: 0.05,
            conflict_radius_m: 0.3,
            miss_radius_m: 1.0,
            ambiguity_ratio: 0.5,
            max_chance: 0.1,
        }
    }
}

/// An estimated alignment of map b into map a.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// The 4-DOF transform: `p_a = a_from_b * p_b`.
    pub a_from_b: Pose,
    /// Covariance of `[tx, ty, tz, yaw]` (m², rad²), yaw about +z of frame a.
    pub covariance: Matrix4<f64>,
    /// `(key in a, key in b)`, one-to-one, sorted by the key in a.
    pub matches: Vec<(MapKey, MapKey)>,
    /// Number of matches (`matches.len()`).
    pub inliers: usize,
    /// RANSAC hypotheses that passed the distance check and were scored.
    pub hypotheses: usize,
}

/// Parameters `[tx, ty, tz, yaw]` of a 4-DOF transform.
type Params = Vector4<f64>;

fn pose_from(params: &Params) -> Pose {
    Pose::new(
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), params[3]),
        Vector3::new(params[0], params[1], params[2]),
    )
}

/// Yaw of a (gravity-aligned) rotation.
fn yaw_of(q: &UnitQuaternion<f64>) -> f64 {
    let r = q.to_rotation_matrix();
    r[(1, 0)].atan2(r[(0, 0)])
}

fn wrap_angle(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + std::f64::consts::TAU
    } else {
        w
    }
}

/// Weighted least-squares 4-DOF transform with `dst ≈ T · src` (yaw about +z and translation).
///
/// Yaw by 2-D Procrustes on the weighted, centred x, y; translation from the weighted centroids.
/// `None` when the lengths differ, there is no point, a weight is negative or non-finite, the
/// weights sum to zero, or the x, y spread is too small to fix the yaw (all points at one x, y).
pub fn umeyama_4dof(src: &[Vector3<f64>], dst: &[Vector3<f64>], weights: &[f64]) -> Option<Pose> {
    if src.len() != dst.len() || src.len() != weights.len() || src.is_empty() {
        return None;
    }
    if weights.iter().any(|w| !w.is_finite() || *w < 0.0) {
        return None;
    }
    let total: f64 = weights.iter().sum();
    if total <= 0.0 {
        return None;
    }
    let centroid = |pts: &[Vector3<f64>]| {
        pts.iter()
            .zip(weights)
            .fold(Vector3::zeros(), |acc, (p, w)| acc + p * *w)
            / total
    };
    let (cs, cd) = (centroid(src), centroid(dst));
    let (mut sxx, mut sxy, mut spread) = (0.0, 0.0, 0.0);
    for ((s, d), w) in src.iter().zip(dst).zip(weights) {
        let (s, d) = (s - cs, d - cd);
        // Σ w (s·d) and Σ w (s × d)_z over x, y.
        sxx += w * (s.x * d.x + s.y * d.y);
        sxy += w * (s.x * d.y - s.y * d.x);
        spread += w * (s.x * s.x + s.y * s.y + d.x * d.x + d.y * d.y);
    }
    // With no x, y spread the yaw is unobservable (sxx = sxy = 0 up to rounding).
    if spread.is_nan() || spread <= 1e-12 * total || sxx.hypot(sxy) <= 1e-9 * spread {
        return None;
    }
    let yaw = sxy.atan2(sxx);
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let translation = cd - rotation * cs;
    if !translation.iter().all(|x| x.is_finite()) {
        return None;
    }
    Some(Pose::new(rotation, translation))
}

/// A candidate pair: indices into a and b.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    ia: usize,
    ib: usize,
}

/// Mahalanobis d² of `r = p_a − T p_b` under `S = Σ_a + R Σ_b Rᵀ + extra I (+ J P Jᵀ)` when it
/// is below the gate. A cheap exact pre-check (`d² ≥ |r|² / trace S`, as the largest eigenvalue
/// of S is at most its trace) spares the solve for candidates far outside the gate.
fn gated_d2(
    pa: &MapPoint,
    pb: &MapPoint,
    a_from_b: &Pose,
    r_mat: &Matrix3<f64>,
    t_cov: Option<&Matrix4<f64>>,
    extra_var: f64,
    gate: f64,
) -> Option<f64> {
    let r = pa.position - a_from_b.transform_point(&pb.position);
    let mut s =
        pa.covariance + r_mat * pb.covariance * r_mat.transpose() + Matrix3::identity() * extra_var;
    if let Some(p) = t_cov {
        let j = jacobian(r_mat, &pb.position);
        s += j * p * j.transpose();
    }
    let trace = s.trace();
    if trace.is_nan() || trace <= 0.0 || r.norm_squared() > gate * trace {
        return None;
    }
    let d2 = r.dot(&s.cholesky()?.solve(&r));
    (d2.is_finite() && d2 < gate).then_some(d2)
}

/// `∂(p_a − T p_b)/∂[tx, ty, tz, yaw]`.
fn jacobian(r_mat: &Matrix3<f64>, pb: &Vector3<f64>) -> Matrix3x4<f64> {
    let rb = r_mat * pb;
    // d(Rz(ψ) b)/dψ = ẑ × (R b) = [−(Rb)_y, (Rb)_x, 0].
    Matrix3x4::new(
        -1.0, 0.0, 0.0, rb.y, //
        0.0, -1.0, 0.0, -rb.x, //
        0.0, 0.0, -1.0, 0.0,
    )
}

/// Gated candidates made one-to-one greedily by d²: `(index, d²)` of the kept ones.
fn one_to_one(scored: &mut [(usize, f64)], cands: &[Candidate]) -> Vec<(usize, f64)> {
    scored.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
    let mut used_a = std::collections::BTreeSet::new();
    let mut used_b = std::collections::BTreeSet::new();
    let mut kept = Vec::new();
    for &(c, d2) in scored.iter() {
        let Candidate { ia, ib } = cands[c];
        if used_a.contains(&ia) || used_b.contains(&ib) {
            continue;
        }
        used_a.insert(ia);
        used_b.insert(ib);
        kept.push((c, d2));
    }
    kept
}

fn inliers(
    a: &[MapPoint],
    b: &[MapPoint],
    cands: &[Candidate],
    a_from_b: &Pose,
    t_cov: Option<&Matrix4<f64>>,
    cfg: &AlignConfig,
) -> Vec<(usize, f64)> {
    let extra_var = cfg.extra_sigma_m * cfg.extra_sigma_m;
    let r_mat = a_from_b.rotation_matrix();
    let mut scored: Vec<(usize, f64)> = cands
        .iter()
        .enumerate()
        .filter_map(|(i, c)| {
            gated_d2(
                &a[c.ia],
                &b[c.ib],
                a_from_b,
                &r_mat,
                t_cov,
                extra_var,
                cfg.chi2_gate,
            )
            .map(|d2| (i, d2))
        })
        .collect();
    one_to_one(&mut scored, cands)
}

/// Whether two candidates can both be right: distinct keys and the a-side distance agreeing
/// with the b-side distance within the gate.
fn distances_agree(
    a: &[MapPoint],
    b: &[MapPoint],
    c1: Candidate,
    c2: Candidate,
    extra_var: f64,
    gate: f64,
) -> bool {
    if c1.ia == c2.ia || c1.ib == c2.ib {
        return false;
    }
    let da = a[c1.ia].position - a[c2.ia].position;
    let db = b[c1.ib].position - b[c2.ib].position;
    let (la, lb) = (da.norm(), db.norm());
    if la == 0.0 || lb == 0.0 {
        return false;
    }
    let (ua, ub) = (da / la, db / lb);
    let var = ua.dot(&((a[c1.ia].covariance + a[c2.ia].covariance) * ua))
        + ub.dot(&((b[c1.ib].covariance + b[c2.ib].covariance) * ub))
        + 4.0 * extra_var;
    let d = la - lb;
    var > 0.0 && d * d < gate * var
}

/// Gauss–Newton on `Σ rᵢᵀ Sᵢ⁻¹ rᵢ` over the given matches; returns the parameters.
fn refine(
    a: &[MapPoint],
    b: &[MapPoint],
    cands: &[Candidate],
    matched: &[(usize, f64)],
    start: Params,
    extra_var: f64,
) -> Option<Params> {
    let mut params = start;
    for _ in 0..10 {
        let (h, g) = normal_equations(a, b, cands, matched, &params, extra_var)?;
        let step = -h.cholesky()?.solve(&g);
        params += step;
        params[3] = wrap_angle(params[3]);
        if step.amax() < 1e-10 {
            break;
        }
    }
    params.iter().all(|x| x.is_finite()).then_some(params)
}

/// The weighted least-squares normal equations `(Σᵢ Jᵢᵀ Sᵢ⁻¹ Jᵢ, Σᵢ Jᵢᵀ Sᵢ⁻¹ rᵢ)` of the matched
/// pairs at `params`, `Sᵢ` the pair's joint covariance plus `extra_var` on the diagonal.
fn normal_equations(
    a: &[MapPoint],
    b: &[MapPoint],
    cands: &[Candidate],
    matched: &[(usize, f64)],
    params: &Params,
    extra_var: f64,
) -> Option<(Matrix4<f64>, Vector4<f64>)> {
    let r_mat = pose_from(params).rotation_matrix();
    let t = Vector3::new(params[0], params[1], params[2]);
    let mut h = Matrix4::zeros();
    let mut g = Vector4::zeros();
    for &(c, _) in matched {
        let (pa, pb) = (&a[cands[c].ia], &b[cands[c].ib]);
        let r = pa.position - (r_mat * pb.position + t);
        let s = pa.covariance
            + r_mat * pb.covariance * r_mat.transpose()
            + Matrix3::identity() * extra_var;
        let w = s.try_inverse()?;
        let j = jacobian(&r_mat, &pb.position);
        h += j.transpose() * w * j;
        g += j.transpose() * w * r;
    }
    Some((h, g))
}

/// All pairs with equal tag ids, in the order of a, then b.
fn candidates(a: &[MapPoint], b: &[MapPoint]) -> Vec<Candidate> {
    let mut by_id: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    for (ib, p) in b.iter().enumerate() {
        by_id.entry(p.tag_id).or_default().push(ib);
    }
    let mut out = Vec::new();
    for (ia, p) in a.iter().enumerate() {
        if let Some(bs) = by_id.get(&p.tag_id) {
            out.extend(bs.iter().map(|&ib| Candidate { ia, ib }));
        }
    }
    out
}

fn params_of(pose: &Pose) -> Params {
    let t = pose.translation;
    Vector4::new(t.x, t.y, t.z, yaw_of(&pose.rotation))
}

/// Whether matches `c1`, `c2` agree on their relative geometry in both maps: under the 4-DOF
/// transform the horizontal distance and the height difference are invariant, so their
/// differences between the maps, over their variances (both points of both maps, plus the
/// robustness term), must pass χ²₂ 99 %.
fn pairwise_consistent(
    a: &[MapPoint],
    b: &[MapPoint],
    c1: Candidate,
    c2: Candidate,
    extra_var: f64,
) -> bool {
    let da = a[c1.ia].position - a[c2.ia].position;
    let db = b[c1.ib].position - b[c2.ib].position;
    let (ha, hb) = (da.xy().norm(), db.xy().norm());
    let ca = a[c1.ia].covariance + a[c2.ia].covariance;
    let cb = b[c1.ib].covariance + b[c2.ib].covariance;
    let along = |d: &Vector3<f64>, h: f64, c: &Matrix3<f64>| {
        if h > 1e-9 {
            let u = Vector3::new(d.x / h, d.y / h, 0.0);
            u.dot(&(c * u))
        } else {
            c[(0, 0)].max(c[(1, 1)])
        }
    };
    let var_h = along(&da, ha, &ca) + along(&db, hb, &cb) + 4.0 * extra_var;
    let var_z = ca[(2, 2)] + cb[(2, 2)] + 4.0 * extra_var;
    let (eh, ez) = (ha - hb, da.z - db.z);
    var_h > 0.0 && var_z > 0.0 && eh * eh / var_h + ez * ez / var_z < CHI2_2DOF_99
}

/// The largest set of `kept` matches that are pairwise consistent ([`pairwise_consistent`]):
/// the maximum clique of their consistency graph (Bron–Kerbosch with pivoting, over at most
/// [`PCM_EXACT`] matches; above that, greedily by degree). Returned in `kept`'s order.
fn max_consistent(
    a: &[MapPoint],
    b: &[MapPoint],
    cands: &[Candidate],
    kept: &[(usize, f64)],
    extra_var: f64,
) -> Vec<(usize, f64)> {
    let n = kept.len();
    let mut adj = vec![vec![false; n]; n];
    for i in 0..n {
        for j in i + 1..n {
            let ok = pairwise_consistent(a, b, cands[kept[i].0], cands[kept[j].0], extra_var);
            adj[i][j] = ok;
            adj[j][i] = ok;
        }
    }
    if adj
        .iter()
        .enumerate()
        .all(|(i, row)| row.iter().enumerate().all(|(j, &x)| x || i == j))
    {
        return kept.to_vec();
    }
    let clique = if n <= PCM_EXACT {
        max_clique(&adj)
    } else {
        greedy_clique(&adj)
    };
    clique.into_iter().map(|i| kept[i]).collect()
}

/// Matches above which [`max_consistent`] is greedy rather than exact.
const PCM_EXACT: usize = 64;

/// A maximum clique of `adj` (symmetric, at most 64 vertices), ascending; the first found
/// among equals (deterministic).
fn max_clique(adj: &[Vec<bool>]) -> Vec<usize> {
    let n = adj.len();
    let nb: Vec<u64> = (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| adj[i][j])
                .fold(0u64, |m, j| m | (1 << j))
        })
        .collect();
    fn expand(nb: &[u64], r: u64, mut p: u64, mut x: u64, best: &mut u64) {
        if p == 0 {
            if x == 0 && r.count_ones() > best.count_ones() {
                *best = r;
            }
            return;
        }
        if r.count_ones() + p.count_ones() <= best.count_ones() {
            return;
        }
        let pivot = (p | x).trailing_zeros() as usize;
        let mut candidates = p & !nb[pivot];
        while candidates != 0 {
            let v = candidates.trailing_zeros() as usize;
            candidates &= candidates - 1;
            expand(nb, r | (1 << v), p & nb[v], x & nb[v], best);
            p &= !(1 << v);
            x |= 1 << v;
        }
    }
    let all = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
    let mut best = 0u64;
    expand(&nb, 0, all, 0, &mut best);
    (0..n).filter(|&i| best & (1 << i) != 0).collect()
}

/// A large clique of `adj` by repeatedly taking the vertex with most neighbours among those
/// left that are adjacent to every vertex taken.
fn greedy_clique(adj: &[Vec<bool>]) -> Vec<usize> {
    let n = adj.len();
    let mut left: Vec<usize> = (0..n).collect();
    let mut taken = Vec::new();
    while !left.is_empty() {
        let degree = |v: usize| left.iter().filter(|&&u| adj[v][u]).count();
        let Some(&v) = left
            .iter()
            .max_by_key(|&&v| (degree(v), std::cmp::Reverse(v)))
        else {
            break;
        };
        taken.push(v);
        left.retain(|&u| u != v && adj[v][u]);
    }
    taken.sort_unstable();
    taken
}

/// Whether a distinct hypothesis has, beyond the three matches every hypothesis has by
/// construction, at least `cfg.ambiguity_ratio` of the final alignment's support beyond three,
/// and would itself pass the negative-evidence test (no more [`conflicts`] than matches): the
/// ratio test of place recognition, on RANSAC's own hypotheses. Distinct: it puts the centroid
/// of b's matched points more than three times `cfg.conflict_radius_m` from where the final
/// transform `params` puts it, or differs in yaw by more than 20° (a shift by a tag spacing, a
/// turn by a quarter on a grid). Without the conflict condition, large maps on a grid with few
/// ids always had a rival: a quarter turn puts every landed tag on a tag, a sixth of them with
/// the same id (`aliased-strip`: 18 such matches against the true 29, with 60 conflicts).
fn ambiguous(
    (grid, b): (&ConflictGrid<'_>, &[MapPoint]),
    scored: &[(usize, Params)],
    params: &Params,
    centroid_b: &Vector3<f64>,
    inliers: usize,
    cfg: &AlignConfig,
) -> bool {
    let extra = inliers.saturating_sub(3) as f64;
    let here = pose_from(params).transform_point(centroid_b);
    scored.iter().any(|(n, p)| {
        let rival = pose_from(p);
        let moved = (rival.transform_point(centroid_b) - here).norm();
        let dyaw = wrap_angle(p[3] - params[3]).abs();
        let distinct = moved > 3.0 * cfg.conflict_radius_m || dyaw > 20f64.to_radians();
        distinct
            && *n > 3
            && (n - 3) as f64 >= cfg.ambiguity_ratio * extra
            && grid.count(b, &rival) <= *n
    })
}

fn keys(
    a: &[MapPoint],
    b: &[MapPoint],
    cands: &[Candidate],
    m: &[(usize, f64)],
) -> Vec<(MapKey, MapKey)> {
    let mut out: Vec<(MapKey, MapKey)> = m
        .iter()
        .map(|&(c, _)| (a[cands[c].ia].key, b[cands[c].ib].key))
        .collect();
    out.sort_unstable();
    out
}

/// Finds the correspondences between maps a and b and the 4-DOF transform `a_from_b`.
///
/// `None` when fewer than `cfg.min_inliers` one-to-one matches support any hypothesis (no
/// overlap, too few points, only wrong id pairs). Deterministic for a given `cfg.seed` and input
/// order.
pub fn align(a: &[MapPoint], b: &[MapPoint], cfg: &AlignConfig) -> Option<Alignment> {
    let min_inliers = cfg.min_inliers.max(3);
    let cands = candidates(a, b);
    if cands.len() < min_inliers {
        return None;
    }
    let extra_var = cfg.extra_sigma_m * cfg.extra_sigma_m;
    let gate = cfg.chi2_gate;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut best: Option<(usize, f64, Params)> = None;
    // Every scored hypothesis: (inliers, parameters), for the ambiguity test.
    let mut scored: Vec<(usize, Params)> = Vec::new();
    let mut hypotheses = 0;
    let mut agree_1: Vec<usize> = Vec::new();
    for _ in 0..cfg.ransac_iterations {
        let c1 = cands[rng.random_range(0..cands.len())];
        agree_1.clear();
        agree_1.extend(
            (0..cands.len()).filter(|&k| distances_agree(a, b, c1, cands[k], extra_var, gate)),
        );
        if agree_1.len() < 2 {
            continue;
        }
        let c2 = cands[agree_1[rng.random_range(0..agree_1.len())]];
        let agree_12: Vec<usize> = agree_1
            .iter()
            .copied()
            .filter(|&k| distances_agree(a, b, c2, cands[k], extra_var, gate))
            .collect();
        if agree_12.is_empty() {
            continue;
        }
        let c3 = cands[agree_12[rng.random_range(0..agree_12.len())]];
        let triple = [c1, c2, c3];
        let src: Vec<_> = triple.iter().map(|c| b[c.ib].position).collect();
        let dst: Vec<_> = triple.iter().map(|c| a[c.ia].position).collect();
        let weights: Vec<_> = triple
            .iter()
            .map(|c| 1.0 / (a[c.ia].covariance.trace() + b[c.ib].covariance.trace() + extra_var))
            .collect();
        let Some(pose) = umeyama_4dof(&src, &dst, &weights) else {
            continue;
        };
        hypotheses += 1;
        let params = params_of(&pose);
        let kept = inliers(a, b, &cands, &pose, None, cfg);
        scored.push((kept.len(), params));
        let total: f64 = kept.iter().map(|k| k.1).sum();
        let better = match best {
            None => true,
            Some((n, d2, _)) => kept.len() > n || (kept.len() == n && total < d2),
        };
        if better {
            best = Some((kept.len(), total, params));
        }
    }
    let (n, _, mut params) = best?;
    if n < min_inliers {
        return None;
    }
    let mut kept = inliers(a, b, &cands, &pose_from(&params), None, cfg);
    for _ in 0..4 {
        if kept.len() < min_inliers {
            return None;
        }
        params = refine(a, b, &cands, &kept, params, extra_var)?;
        let again = inliers(a, b, &cands, &pose_from(&params), None, cfg);
        let same = again.len() == kept.len() && again.iter().zip(&kept).all(|(x, y)| x.0 == y.0);
        kept = again;
        if same {
            break;
        }
    }
    // Pairwise consistency (PCM, Mangelson et al. 2018): every two matches must agree on their
    // relative geometry in both maps; only the largest set that agrees throughout is kept.
    let consistent = max_consistent(a, b, &cands, &kept, extra_var);
    if consistent.len() < kept.len() {
        kept = consistent;
        if kept.len() < min_inliers {
            return None;
        }
        params = refine(a, b, &cands, &kept, params, extra_var)?;
    }
    if kept.len() < min_inliers {
        return None;
    }
    // Ambiguity: a distinct hypothesis (another transform) with comparable support beyond its
    // minimal sample means the pattern repeats (a grid with few ids): refuse, and wait for
    // more of the maps.
    let centroid_b = kept
        .iter()
        .map(|&(c, _)| b[cands[c].ib].position)
        .sum::<Vector3<f64>>()
        / kept.len() as f64;
    let grid = ConflictGrid::new(a, cfg.conflict_radius_m);
    if ambiguous((&grid, b), &scored, &params, &centroid_b, kept.len(), cfg) {
        return None;
    }
    // The stated covariance from the maps' own covariances, without the robustness term.
    let (stated, _) = normal_equations(a, b, &cands, &kept, &params, 0.0)?;
    let covariance = stated.cholesky()?.inverse();
    let matches = keys(a, b, &cands, &kept);
    let a_from_b = pose_from(&params);
    let conflicts = grid.count(b, &a_from_b);
    if conflicts > matches.len() {
        return None;
    }
    if chance_alignments(a, b, cands.len(), matches.len(), conflicts) > cfg.max_chance {
        return None;
    }
    Some(Alignment {
        a_from_b,
        covariance: (covariance + covariance.transpose()) * 0.5,
        inliers: matches.len(),
        matches,
        hypotheses,
    })
}

/// The expected number of alignments with `matches` matches and `conflicts` conflicts among
/// the hypotheses two unrelated maps offer: how likely the id agreement is by chance.
///
/// Under the null hypothesis (the maps share nothing), a point of b that a transform puts on a
/// landmark of a carries that landmark's id with probability `p`, the maps' id-collision rate:
/// the fraction of pairs of distinct landmarks within either map that share an id, with 20
/// pairs at tag36h11's rate (one in 587) as a prior, so that maps without a repeat get a small
/// `p`, not zero. A hypothesis is fixed by two candidate pairs (4-DOF), so
/// there are at most `candidates²` of them, and each of its other `matches + conflicts − 2`
/// landed points agrees by chance as a binomial draw. The expected count is
/// `candidates² · P[Bin(matches + conflicts − 2, p) ≥ matches − 2]` (a union bound: many
/// hypotheses coincide, so it overstates). Measured with the labels front-end: every false
/// alignment RANSAC found on `aliased` (a 1.5 m grid with 6 ids, 10 seeds) scored 7.4 to 317;
/// every one of the 150 found on `four-auvs-reuse` (100 ids thrice each, 6 seeds, all true)
/// 0.015 or less, most of them 4 matches on maps of 20–40 landmarks.
pub fn chance_alignments(
    a: &[MapPoint],
    b: &[MapPoint],
    candidates: usize,
    matches: usize,
    conflicts: usize,
) -> f64 {
    /// Pairs of landmarks in `m` with equal ids, and all pairs.
    fn collisions(m: &[MapPoint]) -> (f64, f64) {
        let mut count: BTreeMap<u32, f64> = BTreeMap::new();
        for p in m {
            *count.entry(p.tag_id).or_default() += 1.0;
        }
        let same: f64 = count.values().map(|c| c * (c - 1.0) / 2.0).sum();
        let n = m.len() as f64;
        (same, n * (n - 1.0) / 2.0)
    }
    // The prior: PRIOR_PAIRS pairs at tag36h11's rate, one collision in 587.
    const PRIOR_PAIRS: f64 = 20.0;
    let ((sa, na), (sb, nb)) = (collisions(a), collisions(b));
    let p = (sa + sb + PRIOR_PAIRS / 587.0) / (na + nb + PRIOR_PAIRS);
    let trials = (matches + conflicts).saturating_sub(2);
    let successes = matches.saturating_sub(2);
    let hypotheses = (candidates as f64).powi(2);
    hypotheses * binomial_tail(trials, successes, p)
}

/// `P[Bin(n, p) ≥ k]`, summed in log space.
fn binomial_tail(n: usize, k: usize, p: f64) -> f64 {
    if k == 0 {
        return 1.0;
    }
    if k > n {
        return 0.0;
    }
    let ln_choose =
        |n: usize, j: usize| -> f64 { (1..=j).map(|i| ((n - j + i) as f64 / i as f64).ln()).sum() };
    let p = p.clamp(1e-300, 1.0 - 1e-12);
    let (lp, lq) = (p.ln(), (-p).ln_1p());
    (k..=n)
        .map(|j| (ln_choose(n, j) + j as f64 * lp + (n - j) as f64 * lq).exp())
        .sum::<f64>()
        .min(1.0)
}

/// Negative evidence against an alignment `a_from_b`: the points of `b` it puts within
/// `radius` of a point of `a` with another tag id and of no point of `a` with their own (where
/// `a` mapped a different tag: under a true alignment, and errors below half the tags'
/// spacing, the same place holds the same tag). A grid of `radius` cells over `a` in x–y;
/// O(|a| + |b|).
pub fn conflicts(a: &[MapPoint], b: &[MapPoint], a_from_b: &Pose, radius: f64) -> usize {
    ConflictGrid::new(a, radius).count(b, a_from_b)
}

/// [`conflicts`] against one map `a` under many transforms: its grid is built once.
struct ConflictGrid<'m> {
    a: &'m [MapPoint],
    radius: f64,
    /// Indices into `a` by grid cell.
    cells: BTreeMap<(i64, i64), Vec<usize>>,
}

impl<'m> ConflictGrid<'m> {
    fn new(a: &'m [MapPoint], radius: f64) -> Self {
        let mut grid = Self {
            a,
            radius,
            cells: BTreeMap::new(),
        };
        if radius > 0.0 {
            for (i, p) in a.iter().enumerate() {
                let c = grid.cell(&p.position);
                grid.cells.entry(c).or_default().push(i);
            }
        }
        grid
    }

    fn cell(&self, p: &Vector3<f64>) -> (i64, i64) {
        // A grid cell, not a value: a coordinate beyond ±2^63 cells saturating into the edge
        // cell is fine, the distance test decides.
        #[allow(clippy::cast_possible_truncation)]
        let c = (
            (p.x / self.radius).floor() as i64,
            (p.y / self.radius).floor() as i64,
        );
        c
    }

    /// Whether some point of a lies within the radius of `p` (x–y cells, 3-D distance).
    fn near_any(&self, p: &Vector3<f64>) -> bool {
        if self.radius <= 0.0 {
            return false;
        }
        let r2 = self.radius * self.radius;
        let (cx, cy) = self.cell(p);
        (-1..=1).any(|dx| {
            (-1..=1).any(|dy| {
                self.cells
                    .get(&(cx + dx, cy + dy))
                    .into_iter()
                    .flatten()
                    .any(|&i| (self.a[i].position - p).norm_squared() <= r2)
            })
        })
    }

    /// The points of `b` in conflict under `a_from_b`.
    fn count(&self, b: &[MapPoint], a_from_b: &Pose) -> usize {
        if self.radius <= 0.0 || self.a.is_empty() {
            return 0;
        }
        let r2 = self.radius * self.radius;
        b.iter()
            .filter(|q| {
                let p = a_from_b.transform_point(&q.position);
                let (cx, cy) = self.cell(&p);
                let (mut other, mut own) = (false, false);
                for dx in -1..=1 {
                    for dy in -1..=1 {
                        for &i in self.cells.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                            if (self.a[i].position - p).norm_squared() <= r2 {
                                if self.a[i].tag_id == q.tag_id {
                                    own = true;
                                } else {
                                    other = true;
                                }
                            }
                        }
                    }
                }
                other && !own
            })
            .count()
    }
}

/// Matches under a known alignment (known initial poses, or landmarks arriving after
/// [`align`]): id-equal pairs gated by Mahalanobis d² with the alignment's uncertainty
/// `t_cov` (of `[tx, ty, tz, yaw]`) propagated, made one-to-one greedily by d², sorted by the
/// key in a. `a_from_b`'s roll and pitch are used as given.
pub fn match_known(
    a: &[MapPoint],
    b: &[MapPoint],
    a_from_b: &Pose,
    t_cov: &Matrix4<f64>,
    cfg: &AlignConfig,
) -> Vec<(MapKey, MapKey)> {
    let cands = candidates(a, b);
    let kept = inliers(a, b, &cands, a_from_b, Some(t_cov), cfg);
    keys(a, b, &cands, &kept)
}

/// How a standing alignment fares on maps that have grown since it was found ([`verify`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Verdict {
    /// One-to-one id-equal pairs within the match gate under the alignment ([`match_known`]).
    pub matches: usize,
    /// Points of b it puts on a landmark of a with another id and none with their own
    /// ([`conflicts`]).
    pub conflicts: usize,
    /// Points of b it puts where a's robot looked and mapped nothing (no landmark of a within
    /// `miss_radius_m`): counted by the caller, who knows where the robot looked
    /// ([`landed_apart`]); 0 from [`verify`].
    pub misses: usize,
}

impl Verdict {
    /// Whether the maps now contradict the alignment: at least `min_inliers` points against
    /// it (conflicts and misses), and more of them than matches: the conflict test an
    /// alignment passes when it is found ([`align`]), applied to the maps as they are now,
    /// with the misses added. Only negative evidence revokes: the chance test is not applied
    /// again, since a true link's few matches look weaker against a map that has grown
    /// elsewhere without being any less true.
    pub fn contradicts(&self, cfg: &AlignConfig) -> bool {
        let against = self.conflicts + self.misses;
        against >= cfg.min_inliers.max(3) && against > self.matches
    }
}

/// A known alignment `a_from_b` (with `t_cov` of `[tx, ty, tz, yaw]`) checked against maps a and
/// b as they are now: its matches and conflicts. O(candidates + |a| + |b|).
pub fn verify(
    a: &[MapPoint],
    b: &[MapPoint],
    a_from_b: &Pose,
    t_cov: &Matrix4<f64>,
    cfg: &AlignConfig,
) -> Verdict {
    Verdict {
        matches: match_known(a, b, a_from_b, t_cov, cfg).len(),
        conflicts: conflicts(a, b, a_from_b, cfg.conflict_radius_m),
        misses: 0,
    }
}

/// The points of b that `a_from_b` puts farther than `radius` in x–y from every point of a,
/// in a's frame: where a has mapped nothing (a miss, if a's robot looked there).
pub fn landed_apart(
    a: &[MapPoint],
    b: &[MapPoint],
    a_from_b: &Pose,
    radius: f64,
) -> Vec<Vector3<f64>> {
    let grid = ConflictGrid::new(a, radius);
    b.iter()
        .map(|q| a_from_b.transform_point(&q.position))
        .filter(|p| !grid.near_any(p))
        .collect()
}

/// The Mahalanobis d² of one pair under a known alignment: `r = p_a − T p_b` under
/// `Σ_a + R Σ_b Rᵀ + J P Jᵀ` plus the robustness term, as [`match_known`] gates it. None when
/// that covariance is not positive definite.
pub fn pair_d2(
    pa: &MapPoint,
    pb: &MapPoint,
    a_from_b: &Pose,
    t_cov: &Matrix4<f64>,
    cfg: &AlignConfig,
) -> Option<f64> {
    let r_mat = a_from_b.rotation_matrix();
    gated_d2(
        pa,
        pb,
        a_from_b,
        &r_mat,
        Some(t_cov),
        cfg.extra_sigma_m * cfg.extra_sigma_m,
        f64::INFINITY,
    )
}

/// The naive baseline: trust tag ids; pairs the first point of each id in a with the first
/// point of that id in b, sorted by the key in a.
pub fn match_by_id(a: &[MapPoint], b: &[MapPoint]) -> Vec<(MapKey, MapKey)> {
    let mut first_b: BTreeMap<u32, MapKey> = BTreeMap::new();
    for p in b {
        first_b.entry(p.tag_id).or_insert(p.key);
    }
    let mut seen = std::collections::BTreeSet::new();
    let mut out: Vec<(MapKey, MapKey)> = a
        .iter()
        .filter(|p| seen.insert(p.tag_id))
        .filter_map(|p| first_b.get(&p.tag_id).map(|&kb| (p.key, kb)))
        .collect();
    out.sort_unstable();
    out
}

/// The naive alignment that trusts tag ids (`--merge id`, the baseline): every id shared by the
/// two maps is a pair (at least `min_inliers` of them), fitted by unweighted 4-DOF Umeyama, with
/// the covariance the fit's own residuals state ([`fit_covariance`]). All pairs count as
/// inliers, right or wrong; `matches` are the pairs in [`match_by_id`]'s order.
pub fn align_by_id(a: &[MapPoint], b: &[MapPoint], min_inliers: usize) -> Option<Alignment> {
    let pairs = match_by_id(a, b);
    if pairs.len() < min_inliers {
        return None;
    }
    let by_key_a: BTreeMap<MapKey, &MapPoint> = a.iter().map(|p| (p.key, p)).collect();
    let by_key_b: BTreeMap<MapKey, &MapPoint> = b.iter().map(|p| (p.key, p)).collect();
    let (src, dst): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) = pairs
        .iter()
        .filter_map(|(ka, kb)| Some((by_key_b.get(kb)?.position, by_key_a.get(ka)?.position)))
        .unzip();
    let t = umeyama_4dof(&src, &dst, &vec![1.0; src.len()])?;
    Some(Alignment {
        a_from_b: t,
        covariance: fit_covariance(&t, &src, &dst)?,
        inliers: pairs.len(),
        matches: pairs,
        hypotheses: 0,
    })
}

/// The 4-DOF parameters `[tx, ty, tz, yaw]` → Jacobian of `T·p` (3 × 4) at `p` (source frame).
pub(crate) fn transform_jacobian(t: &Pose, p: &Vector3<f64>) -> Matrix3x4<f64> {
    let rp = t.rotation * p;
    let mut j = Matrix3x4::zeros();
    j.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    // d(Rz(ψ) p)/dψ = ẑ × (R p)
    j[(0, 3)] = -rp.y;
    j[(1, 3)] = rp.x;
    j
}

/// Covariance of an unweighted least-squares 4-DOF fit `dst ≈ T src` from its residuals:
/// `σ² (Σ Jᵢᵀ Jᵢ)⁻¹` with `σ² = Σ |rᵢ|² / (3n − 4)`, plus a floor of 1 cm and 0.06°. The naive
/// id-trusting merge states this (what its own fit says about itself) rather than a fixed
/// small covariance: with wrong id pairs the residuals are metres, so its fused terms are
/// weak instead of dragging the receiver's filter (and its data association) metres away.
fn fit_covariance(t: &Pose, src: &[Vector3<f64>], dst: &[Vector3<f64>]) -> Option<Matrix4<f64>> {
    let n = src.len();
    if n < 2 || dst.len() != n {
        return None;
    }
    let mut h = Matrix4::zeros();
    let mut rss = 0.0;
    for (s, d) in src.iter().zip(dst) {
        let j = transform_jacobian(t, s);
        h += j.transpose() * j;
        rss += (d - t.transform_point(s)).norm_squared();
    }
    let dof = (3 * n).saturating_sub(4).max(1) as f64;
    let floor = Matrix4::from_diagonal(&Vector4::new(1e-4, 1e-4, 1e-4, 1e-6));
    let cov = h.try_inverse()? * (rss / dof) + floor;
    cov.iter()
        .all(|x| x.is_finite())
        .then_some((cov + cov.transpose()) * 0.5)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use std::collections::BTreeSet;

    use rand_distr::{Distribution, Normal};

    use super::*;

    /// One synthetic pair of maps with the truth.
    struct Scene {
        a: Vec<MapPoint>,
        b: Vec<MapPoint>,
        a_from_b: Pose,
        /// True correspondences (key in a, key in b).
        truth: BTreeSet<(MapKey, MapKey)>,
    }

    fn yaw_pose(x: f64, y: f64, z: f64, yaw: f64) -> Pose {
        pose_from(&Vector4::new(x, y, z, yaw))
    }

    /// Map a: `n` tags over 40 m × 40 m near the seabed, every id three times. Map b sees the
    /// tags with x above a threshold that leaves `overlap` of a's tags, plus `extra` tags that a
    /// never saw (ids from the same pool, in b's region), in its own frame (random 4-DOF), with
    /// position noise σ ∈ [2, 5] cm per point in both maps, stated in the covariances.
    fn scene(seed: u64, n: usize, overlap: f64, extra_frac: f64) -> Scene {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let ids = n / 3;
        let mut id_list: Vec<u32> = (0..n)
            .map(|i| u32::try_from(i % ids).unwrap() + 100)
            .collect();
        // Shuffle (Fisher–Yates) so equal ids are spread over the map.
        for i in (1..id_list.len()).rev() {
            id_list.swap(i, rng.random_range(0..=i));
        }
        let truth_pts: Vec<Vector3<f64>> = (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-20.0..20.0),
                    -10.0 + rng.random_range(-0.4..0.4),
                )
            })
            .collect();
        let a_from_b = yaw_pose(
            rng.random_range(-20.0..20.0),
            rng.random_range(-20.0..20.0),
            rng.random_range(-0.5..0.5),
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        );
        let b_from_a = a_from_b.inverse();
        let std_normal = Normal::new(0.0, 1.0).unwrap();
        let noisy = |p: &Vector3<f64>, rng: &mut ChaCha8Rng| {
            let s: f64 = rng.random_range(0.02..0.05);
            let n = Vector3::from_fn(|_, _| std_normal.sample(rng)) * s;
            (p + n, Matrix3::identity() * (s * s))
        };
        let a: Vec<MapPoint> = truth_pts
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let (position, covariance) = noisy(p, &mut rng);
                MapPoint {
                    key: MapKey(u32::try_from(i).unwrap()),
                    tag_id: id_list[i],
                    position,
                    covariance,
                }
            })
            .collect();
        let mut xs: Vec<f64> = truth_pts.iter().map(|p| p.x).collect();
        xs.sort_by(f64::total_cmp);
        // A fraction of n, floored: an index is the intent.
        #[allow(clippy::cast_possible_truncation)]
        let x_cut = xs[((1.0 - overlap) * n as f64) as usize];
        let mut b = Vec::new();
        let mut truth = BTreeSet::new();
        for (i, p) in truth_pts.iter().enumerate() {
            if p.x >= x_cut {
                let key = MapKey(1000 + u32::try_from(b.len()).unwrap());
                let (pw, covariance) = noisy(p, &mut rng);
                b.push(MapPoint {
                    key,
                    tag_id: id_list[i],
                    position: b_from_a.transform_point(&pw),
                    covariance,
                });
                truth.insert((MapKey(u32::try_from(i).unwrap()), key));
            }
        }
        let shared = b.len();
        // A fraction of a count, floored: a count is the intent.
        #[allow(clippy::cast_possible_truncation)]
        let extra = (extra_frac * shared as f64) as usize;
        for _ in 0..extra {
            let p = Vector3::new(
                rng.random_range(x_cut..25.0),
                rng.random_range(-20.0..20.0),
                -10.0 + rng.random_range(-0.4..0.4),
            );
            let (pw, covariance) = noisy(&p, &mut rng);
            b.push(MapPoint {
                key: MapKey(1000 + u32::try_from(b.len()).unwrap()),
                tag_id: rng.random_range(0..u32::try_from(ids).unwrap()) + 100,
                position: b_from_a.transform_point(&pw),
                covariance,
            });
        }
        // b's order should not follow a's.
        for i in (1..b.len()).rev() {
            b.swap(i, rng.random_range(0..=i));
        }
        Scene {
            a,
            b,
            a_from_b,
            truth,
        }
    }

    fn precision_recall(
        found: &[(MapKey, MapKey)],
        truth: &BTreeSet<(MapKey, MapKey)>,
    ) -> (usize, usize) {
        let correct = found.iter().filter(|m| truth.contains(m)).count();
        (correct, found.len())
    }

    fn scene_params(seed: u64) -> (usize, f64, f64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        (
            rng.random_range(20..=66) * 3,
            rng.random_range(0.3..0.5),
            rng.random_range(0.1..0.4),
        )
    }

    /// Error of `est` against `truth` as `[tx, ty, tz, yaw]`.
    fn param_error(est: &Pose, truth: &Pose) -> Vector4<f64> {
        let (e, t) = (params_of(est), params_of(truth));
        let mut d = e - t;
        d[3] = wrap_angle(d[3]);
        d
    }

    #[test]
    fn umeyama_4dof_is_exact_on_noiseless_data() {
        let t = yaw_pose(3.0, -7.5, 0.3, 2.4);
        let src: Vec<_> = [
            [0.0, 0.0, -10.0],
            [5.0, 1.0, -9.5],
            [-2.0, 4.0, -10.2],
            [1.0, -3.0, -10.0],
        ]
        .iter()
        .map(|p| Vector3::from(*p))
        .collect();
        let dst: Vec<_> = src.iter().map(|p| t.transform_point(p)).collect();
        let est = umeyama_4dof(&src, &dst, &[1.0, 2.0, 0.5, 1.0]).unwrap();
        assert!(est.approx_eq(&t, 1e-12), "{est:?}");
        // Two points fix a 4-DOF transform.
        let est2 = umeyama_4dof(&src[..2], &dst[..2], &[1.0, 1.0]).unwrap();
        assert!(est2.approx_eq(&t, 1e-12));
        // Degenerate: one point, coincident x, y, bad weights, mismatched lengths.
        assert!(umeyama_4dof(&src[..1], &dst[..1], &[1.0]).is_none());
        let stack = [Vector3::new(1.0, 2.0, -10.0), Vector3::new(1.0, 2.0, -9.0)];
        assert!(umeyama_4dof(&stack, &stack, &[1.0, 1.0]).is_none());
        assert!(umeyama_4dof(&src, &dst, &[1.0, -1.0, 1.0, 1.0]).is_none());
        assert!(umeyama_4dof(&src, &dst, &[0.0; 4]).is_none());
        assert!(umeyama_4dof(&src, &dst[..3], &[1.0; 4]).is_none());
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let params = Vector4::new(1.0, -2.0, 0.3, 0.7);
        let pb = Vector3::new(4.0, -1.5, -10.0);
        let pa = Vector3::new(0.5, 0.5, -9.0);
        let r = |p: &Params| pa - pose_from(p).transform_point(&pb);
        let j = jacobian(&pose_from(&params).rotation_matrix(), &pb);
        for k in 0..4 {
            let mut d = Vector4::zeros();
            d[k] = 1e-6;
            let num = (r(&(params + d)) - r(&(params - d))) / 2e-6;
            assert!((num - j.column(k)).norm() < 1e-8, "column {k}");
        }
    }

    #[test]
    fn align_beats_match_by_id_over_many_seeds() {
        let cfg = AlignConfig::default();
        let (mut a_ok, mut a_found, mut by_id_ok, mut by_id_found, mut true_total) =
            (0, 0, 0, 0, 0);
        let seeds = 40;
        for seed in 0..seeds {
            let (n, overlap, extra) = scene_params(seed);
            let s = scene(seed, n, overlap, extra);
            true_total += s.truth.len();
            let al = align(&s.a, &s.b, &AlignConfig { seed, ..cfg })
                .unwrap_or_else(|| panic!("seed {seed}: no alignment"));
            let (ok, found) = precision_recall(&al.matches, &s.truth);
            a_ok += ok;
            a_found += found;
            let (ok, found) = precision_recall(&match_by_id(&s.a, &s.b), &s.truth);
            by_id_ok += ok;
            by_id_found += found;
            let e = param_error(&al.a_from_b, &s.a_from_b);
            assert!(
                e.xyz().norm() < 0.05,
                "seed {seed}: translation error {e:?}"
            );
            assert!(
                e[3].abs() < 0.3f64.to_radians(),
                "seed {seed}: yaw error {e:?}"
            );
            assert_eq!(al.inliers, al.matches.len());
            let keys_a: BTreeSet<_> = al.matches.iter().map(|m| m.0).collect();
            let keys_b: BTreeSet<_> = al.matches.iter().map(|m| m.1).collect();
            assert!(keys_a.len() == al.matches.len() && keys_b.len() == al.matches.len());
        }
        let precision = a_ok as f64 / a_found as f64;
        let recall = a_ok as f64 / true_total as f64;
        let id_precision = by_id_ok as f64 / by_id_found.max(1) as f64;
        let id_recall = by_id_ok as f64 / true_total as f64;
        assert!(precision >= 0.95, "align precision {precision}");
        assert!(recall >= 0.9, "align recall {recall}");
        // Ids repeat three times, so trusting them is mostly wrong.
        assert!(id_precision < 0.6, "match_by_id precision {id_precision}");
        assert!(id_recall < 0.5 * recall, "match_by_id recall {id_recall}");
    }

    #[test]
    fn covariance_is_consistent() {
        // Without the extra isotropic noise the stated covariances are the true ones, so the
        // NEES of the 4 parameters should average 4 within the 95% χ² band of the mean.
        let cfg = AlignConfig {
            extra_sigma_m: 0.0,
            ..AlignConfig::default()
        };
        let seeds = 60u64;
        let mut nees = 0.0;
        for seed in 0..seeds {
            let (n, overlap, extra) = scene_params(seed + 1000);
            let s = scene(seed + 1000, n, overlap, extra);
            let al = align(&s.a, &s.b, &AlignConfig { seed, ..cfg }).unwrap();
            let e = param_error(&al.a_from_b, &s.a_from_b);
            nees += e.dot(&(al.covariance.try_inverse().unwrap() * e));
        }
        let anees = nees / seeds as f64;
        // χ²_{240} 2.5% and 97.5% quantiles are 198.98 and 284.80; divided by 60.
        assert!((3.316..=4.747).contains(&anees), "ANEES {anees}");
    }

    /// A map of `n` tags from the same id pool as [`scene`]'s but at other places (no tag shared
    /// with a), in a frame of its own.
    fn unrelated(seed: u64, n: usize, ids: u32) -> Vec<MapPoint> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xdead);
        (0..n)
            .map(|i| MapPoint {
                key: MapKey(5000 + u32::try_from(i).unwrap()),
                tag_id: 100 + rng.random_range(0..ids),
                position: Vector3::new(
                    rng.random_range(-15.0..15.0),
                    rng.random_range(-15.0..15.0),
                    -10.0 + rng.random_range(-0.4..0.4),
                ),
                covariance: Matrix3::identity() * 0.035f64.powi(2),
            })
            .collect()
    }

    /// Tags on a jittered 1 m grid over 20 × 20 m, ids drawn from 50 (each about 8 times).
    fn grid_map() -> Vec<MapPoint> {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        (0..400)
            .map(|k| MapPoint {
                key: MapKey(k),
                tag_id: rng.random_range(0..50),
                position: Vector3::new(
                    f64::from(k % 20) - 10.0 + rng.random_range(-0.1..0.1),
                    f64::from(k / 20) - 10.0 + rng.random_range(-0.1..0.1),
                    -10.0,
                ),
                covariance: Matrix3::identity() * 0.03f64.powi(2),
            })
            .collect()
    }

    /// A true alignment has no conflicts; a false one on the same maps has many. A coincidence
    /// of four reused ids under a transform that puts b's other tags on a's (different) tags is
    /// an alignment without the negative evidence, and rejected with it.
    #[test]
    fn conflicting_tags_reject_a_coincidence_of_reused_ids() {
        let a = grid_map();
        let a_from_b = yaw_pose(2.0, -1.0, 0.0, 0.8);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let b: Vec<MapPoint> = a
            .iter()
            .filter(|p| p.position.x > 0.0)
            .map(|p| MapPoint {
                key: MapKey(1000 + p.key.0),
                position: a_from_b.inverse().transform_point(
                    &(p.position + Vector3::new(rng.random_range(-0.05..0.05), 0.0, 0.0)),
                ),
                ..*p
            })
            .collect();
        assert_eq!(conflicts(&a, &b, &a_from_b, 0.3), 0);
        let turned = a_from_b * yaw_pose(0.0, 0.0, 0.0, 3.04);
        assert!(conflicts(&a, &b, &turned, 0.3) > 20);
        let al = align(&a, &b, &AlignConfig::default()).unwrap();
        assert!(al.inliers > 150, "{}", al.inliers);

        // Under `false_t` four of b's tags sit on a's tags of their ids, and 30 more on a's
        // tags of other ids (drawn at random).
        let false_t = yaw_pose(-3.0, 4.0, 0.0, 3.04);
        let fake: Vec<MapPoint> = a
            .iter()
            .step_by(7)
            .take(34)
            .enumerate()
            .map(|(k, p)| MapPoint {
                key: MapKey(2000 + u32::try_from(k).unwrap()),
                tag_id: if k < 4 {
                    p.tag_id
                } else {
                    (p.tag_id + rng.random_range(1..50)) % 50
                },
                position: false_t.inverse().transform_point(&p.position),
                covariance: p.covariance,
            })
            .collect();
        // Negative evidence alone (the ambiguity and chance tests, which refuse it too, left
        // out).
        let loose = AlignConfig {
            conflict_radius_m: 0.0,
            ambiguity_ratio: f64::INFINITY,
            max_chance: f64::INFINITY,
            ..AlignConfig::default()
        };
        let unsure = AlignConfig {
            ambiguity_ratio: AlignConfig::default().ambiguity_ratio,
            ..loose
        };
        assert!(align(&a, &fake, &unsure).is_none(), "ambiguous");
        let by_chance = AlignConfig {
            max_chance: AlignConfig::default().max_chance,
            ..loose
        };
        assert!(align(&a, &fake, &by_chance).is_none(), "50 ids: chance");
        let coincidence = align(&a, &fake, &loose).unwrap();
        let against = conflicts(&a, &fake, &coincidence.a_from_b, 0.3);
        println!(
            "coincidence: {} inliers, {against} conflicts",
            coincidence.inliers
        );
        assert!(coincidence.inliers >= 4 && against > coincidence.inliers);
        assert!(align(&a, &fake, &AlignConfig::default()).is_none());
    }

    #[test]
    fn no_overlap_or_wrong_ids_give_none() {
        let cfg = AlignConfig::default();
        let (mut none_unrelated, mut none_wrong) = (0, 0);
        let seeds = 100;
        for seed in 0..seeds {
            let s = scene(seed, 120, 0.4, 0.3);
            // No overlap: b saw other tags (same ids) elsewhere.
            let other = unrelated(seed, 60, 40);
            none_unrelated +=
                usize::from(align(&s.a, &other, &AlignConfig { seed, ..cfg }).is_none());
            // All id pairs wrong: every tag of b relabelled, so no shared tag keeps its id.
            let wrong: Vec<MapPoint> =
                s.b.iter()
                    .map(|p| MapPoint {
                        tag_id: (p.tag_id - 100 + 7) % 40 + 100,
                        ..*p
                    })
                    .collect();
            none_wrong += usize::from(align(&s.a, &wrong, &AlignConfig { seed, ..cfg }).is_none());
        }
        // A chance consensus of a few wrong pairs: pairwise consistency, negative evidence and
        // the ambiguity test refuse every one (before them, up to 5 in 100 were allowed).
        let seeds = usize::try_from(seeds).unwrap();
        assert_eq!(none_unrelated, seeds, "unrelated maps refused");
        assert_eq!(none_wrong, seeds, "relabelled maps refused");
    }

    /// team-8's documented false merge, rebuilt (docs/seif.md, "Cost per frame"): auv5 aligned
    /// auv4's map 54 m and 76° off on five id-matched pairs, all on landmarks it had imported
    /// from auv6, whose sparse coverage left the conflict test nothing to see. Here: map a is
    /// 75 tags of its own survey plus 5 imported ones, far from it and alone in their region;
    /// map b is 80 tags of its own, five of which sit, under the false transform, on the
    /// imported tags with their ids; under it every other tag of b lands where a has none, so
    /// it has no conflict. Ids come from a pool of 40, each about twice in each map (team-8:
    /// about 8 times in a robot's map of its 587). Pairwise consistency and the conflict test
    /// accept it (as they did); the chance test refuses it (0.42 expected chance alignments
    /// this strong, against the bound 0.1), and so does the default configuration.
    #[test]
    fn the_54_m_76_degree_false_merge_of_team_8_is_refused() {
        let mut rng = ChaCha8Rng::seed_from_u64(54);
        let false_t = yaw_pose(30.0, 45.0, 0.0, 76f64.to_radians());
        assert!((false_t.translation.norm() - 54.1).abs() < 0.1);
        let cov = Matrix3::identity() * 0.035f64.powi(2);
        let point = |k: u32, tag_id: u32, x: f64, y: f64| MapPoint {
            key: MapKey(k),
            tag_id,
            position: Vector3::new(x, y, -10.0),
            covariance: cov,
        };
        let mut b = Vec::new();
        for k in 0..80u32 {
            let (id, x, y) = (
                rng.random_range(0..40),
                rng.random_range(0.0..20.0),
                rng.random_range(0.0..20.0),
            );
            b.push(point(1000 + k, id, x, y));
        }
        // a's own survey, well away from where the false transform puts b.
        let mut a = Vec::new();
        for k in 0..75u32 {
            let (id, x, y) = (
                rng.random_range(0..40),
                rng.random_range(-80.0..-50.0),
                rng.random_range(0.0..20.0),
            );
            a.push(point(k, id, x, y));
        }
        // The five imported tags: exactly where five of b's tags fall, with their ids.
        for (n, k) in [3usize, 17, 31, 52, 68].into_iter().enumerate() {
            let q = &mut b[k];
            q.position.x += 0.3;
            let at = false_t.transform_point(&q.position);
            a.push(MapPoint {
                key: MapKey(500 + u32::try_from(n).unwrap()),
                tag_id: q.tag_id,
                position: at + Vector3::new(0.02, -0.01, 0.0),
                covariance: cov,
            });
        }
        assert_eq!(conflicts(&a, &b, &false_t, 0.3), 0);
        let loose = AlignConfig {
            ambiguity_ratio: f64::INFINITY,
            max_chance: f64::INFINITY,
            ..AlignConfig::default()
        };
        let accepted = align(&a, &b, &loose).expect("PCM and the conflict test accept it");
        let e = params_of(&(accepted.a_from_b.inverse() * false_t));
        println!(
            "false alignment: {} inliers, {:.3} m and {:.4} rad from the planted transform",
            accepted.inliers,
            e.xyz().norm(),
            e[3]
        );
        assert!(accepted.inliers >= 5, "{}", accepted.inliers);
        assert!(e.xyz().norm() < 0.2 && e[3].abs() < 0.01, "{e:?}");
        let n = candidates(&a, &b).len();
        let chance = chance_alignments(&a, &b, n, accepted.inliers, 0);
        println!("expected chance alignments {chance:.2}");
        assert!(
            chance > AlignConfig::default().max_chance,
            "chance {chance}"
        );
        let chance_only = AlignConfig {
            max_chance: AlignConfig::default().max_chance,
            ..loose
        };
        assert!(align(&a, &b, &chance_only).is_none(), "the chance test");
        assert!(align(&a, &b, &AlignConfig::default()).is_none());
    }

    /// Few ids on a grid: four matches are what chance gives; a hundred ids: five are not.
    #[test]
    fn chance_alignments_tell_id_reuse_from_evidence() {
        let point = |k: u32, tag_id: u32, x: f64, y: f64| MapPoint {
            key: MapKey(k),
            tag_id,
            position: Vector3::new(x, y, -10.0),
            covariance: Matrix3::identity() * 1e-3,
        };
        let map = |n: u32, ids: u32| -> Vec<MapPoint> {
            (0..n)
                .map(|i| {
                    let (x, y) = (f64::from(i % 4) * 1.5, f64::from(i / 4) * 1.5);
                    point(i, (i * 7) % ids, x, y)
                })
                .collect()
        };
        let count = |a: &[MapPoint], b: &[MapPoint]| candidates(a, b).len();
        // 12 landmarks, 6 ids twice each in both maps.
        let (a, b) = (map(12, 6), map(12, 6));
        let aliased = chance_alignments(&a, &b, count(&a, &b), 4, 0);
        assert!(aliased > 1.0, "{aliased}");
        assert!(chance_alignments(&a, &b, count(&a, &b), 4, 4) > aliased);
        // 30 landmarks whose ids repeat only by the seeds' draw: ids 0..100 thrice over 300.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut reused = |n: u32| -> Vec<MapPoint> {
            (0..n)
                .map(|i| point(i, rng.random_range(0..100), f64::from(i), 0.0))
                .collect()
        };
        let (a, b) = (reused(30), reused(30));
        let five = chance_alignments(&a, &b, count(&a, &b), 5, 0);
        assert!(five < 1e-3, "{five}");
        assert!(chance_alignments(&a, &b, count(&a, &b), 6, 0) < five);
        // Unique ids: no collision, only the prior.
        let unique: Vec<MapPoint> = (0..8).map(|i| point(i, i, f64::from(i), 0.0)).collect();
        assert!(chance_alignments(&unique, &unique, 8, 4, 0) < 1e-3);
    }

    /// The exact maximum clique against brute force on small random graphs; the greedy one is a
    /// clique.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn max_clique_is_maximum() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..200 {
            let n = rng.random_range(1..12);
            let p = rng.random_range(0.2..0.95);
            let mut adj = vec![vec![false; n]; n];
            for i in 0..n {
                for j in i + 1..n {
                    let e = rng.random_bool(p);
                    adj[i][j] = e;
                    adj[j][i] = e;
                }
            }
            let is_clique = |set: &[usize]| {
                set.iter()
                    .all(|&i| set.iter().all(|&j| i == j || adj[i][j]))
            };
            let best = (0u32..1 << n)
                .filter(|m| is_clique(&(0..n).filter(|&i| m & (1 << i) != 0).collect::<Vec<_>>()))
                .map(u32::count_ones)
                .max()
                .unwrap();
            let c = max_clique(&adj);
            assert!(is_clique(&c));
            assert_eq!(u32::try_from(c.len()).unwrap(), best);
            assert!(is_clique(&greedy_clique(&adj)));
        }
    }

    /// PCM: a match whose point sits a metre from where its relative geometry to the others
    /// says is dropped; the rest agree pairwise and stay.
    #[test]
    fn pairwise_consistency_drops_the_match_that_disagrees() {
        let t = yaw_pose(3.0, -2.0, 0.1, 0.8);
        let pts: Vec<Vector3<f64>> = (0..6)
            .map(|k| Vector3::new(f64::from(k) * 1.7, f64::from(k % 3) * 2.1, -10.0))
            .collect();
        let cov = Matrix3::identity() * 0.02f64.powi(2);
        let a: Vec<MapPoint> = pts
            .iter()
            .enumerate()
            .map(|(k, p)| MapPoint {
                key: MapKey(u32::try_from(k).unwrap()),
                tag_id: u32::try_from(k).unwrap(),
                position: *p,
                covariance: cov,
            })
            .collect();
        let b: Vec<MapPoint> = a
            .iter()
            .map(|p| MapPoint {
                key: MapKey(p.key.0 + 100),
                position: t.inverse().transform_point(&p.position)
                    + if p.key.0 == 4 {
                        Vector3::new(1.0, 0.0, 0.0)
                    } else {
                        Vector3::zeros()
                    },
                ..*p
            })
            .collect();
        let cands = candidates(&a, &b);
        let kept: Vec<(usize, f64)> = (0..cands.len()).map(|c| (c, 0.0)).collect();
        let consistent = max_consistent(&a, &b, &cands, &kept, 0.0);
        let left: Vec<u32> = consistent
            .iter()
            .map(|&(c, _)| a[cands[c].ia].key.0)
            .collect();
        assert_eq!(left, vec![0, 1, 2, 3, 5]);
    }

    /// Perceptual aliasing: tags on a 2 m grid whose ids repeat with period two in x and y. Map b
    /// holds a patch of it; every shift by two cells fits as well as the true one, so the
    /// alignment is refused as ambiguous (and negative evidence cannot tell: the shifted patch
    /// sits on tags of its own ids). With ids reused without a period the same patch aligns.
    #[test]
    fn a_repeating_pattern_is_refused_as_ambiguous() {
        let grid = |id: &dyn Fn(usize, usize) -> u32| -> Vec<MapPoint> {
            (0..10)
                .flat_map(|i| (0..10).map(move |j| (i, j)))
                .map(|(i, j)| MapPoint {
                    key: MapKey(u32::try_from(i * 10 + j).unwrap()),
                    tag_id: id(i, j),
                    position: Vector3::new(i as f64 * 2.0, j as f64 * 2.0, -10.0),
                    covariance: Matrix3::identity() * 0.02f64.powi(2),
                })
                .collect()
        };
        let t = yaw_pose(-7.0, 3.0, 0.0, 1.1);
        let patch = |a: &[MapPoint]| -> Vec<MapPoint> {
            a.iter()
                .filter(|p| {
                    (6.0..=12.0).contains(&p.position.x) && (4.0..=10.0).contains(&p.position.y)
                })
                .map(|p| MapPoint {
                    key: MapKey(p.key.0 + 1000),
                    position: t.inverse().transform_point(&p.position),
                    ..*p
                })
                .collect()
        };
        let periodic = grid(&|i, j| u32::try_from((i % 2) * 2 + j % 2).unwrap());
        assert!(align(&periodic, &patch(&periodic), &AlignConfig::default()).is_none());
        // Ids drawn at random from 40 (each used about 2.5 times), with no period.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let ids: Vec<u32> = (0..100).map(|_| rng.random_range(0..40)).collect();
        let unique = grid(&|i, j| ids[i * 10 + j]);
        let al = align(&unique, &patch(&unique), &AlignConfig::default()).unwrap();
        assert_eq!(al.inliers, 16);
        assert!((al.a_from_b.translation - t.translation).norm() < 0.05);
    }

    #[test]
    fn too_few_points_give_none() {
        let s = scene(3, 120, 0.4, 0.0);
        let cfg = AlignConfig::default();
        // Three shared points cannot reach min_inliers = 4.
        let few: Vec<MapPoint> =
            s.b.iter()
                .filter(|p| s.truth.iter().any(|t| t.1 == p.key))
                .take(3)
                .copied()
                .collect();
        assert!(align(&s.a, &few, &cfg).is_none());
        assert!(align(&s.a, &[], &cfg).is_none());
        assert!(align(&[], &s.b, &cfg).is_none());
        // ...while eight are enough.
        let some: Vec<MapPoint> =
            s.b.iter()
                .filter(|p| s.truth.iter().any(|t| t.1 == p.key))
                .take(8)
                .copied()
                .collect();
        let al = align(&s.a, &some, &cfg).unwrap();
        assert!(al.inliers >= 7, "{} inliers", al.inliers);
    }

    #[test]
    fn deterministic_for_a_seed() {
        let s = scene(11, 150, 0.4, 0.3);
        let cfg = AlignConfig {
            seed: 5,
            ..AlignConfig::default()
        };
        let x = align(&s.a, &s.b, &cfg).unwrap();
        let y = align(&s.a, &s.b, &cfg).unwrap();
        assert_eq!(x, y);
    }

    #[test]
    fn match_known_with_a_good_alignment_finds_the_truth() {
        let cfg = AlignConfig::default();
        let (mut ok, mut found, mut total) = (0, 0, 0);
        for seed in 0..10 {
            let s = scene(seed + 50, 150, 0.4, 0.3);
            // The true transform with 5 cm / 0.2° of stated uncertainty.
            let t_cov = Matrix4::from_diagonal(&Vector4::new(
                0.05f64.powi(2),
                0.05f64.powi(2),
                0.05f64.powi(2),
                0.2f64.to_radians().powi(2),
            ));
            let m = match_known(&s.a, &s.b, &s.a_from_b, &t_cov, &cfg);
            let (c, f) = precision_recall(&m, &s.truth);
            ok += c;
            found += f;
            total += s.truth.len();
            // With a wrong transform (2 m off) nothing should pass.
            let off = Pose::from_translation(Vector3::new(2.0, 0.0, 0.0)) * s.a_from_b;
            let bad = match_known(&s.a, &s.b, &off, &t_cov, &cfg);
            let (c, _) = precision_recall(&bad, &s.truth);
            assert!(c <= 1, "seed {seed}: {c} true matches through a 2 m error");
        }
        assert!(ok as f64 / found as f64 >= 0.95);
        assert!(ok as f64 / total as f64 >= 0.95);
    }

    #[test]
    fn match_by_id_takes_the_first_point_per_id() {
        let p = |key, tag_id| MapPoint {
            key: MapKey(key),
            tag_id,
            position: Vector3::zeros(),
            covariance: Matrix3::identity(),
        };
        let a = [p(5, 1), p(2, 1), p(9, 2), p(4, 3)];
        let b = [p(20, 2), p(21, 1), p(22, 1)];
        assert_eq!(
            match_by_id(&a, &b),
            vec![(MapKey(5), MapKey(21)), (MapKey(9), MapKey(20))]
        );
    }

    /// Trusting ids recovers the transform of two maps whose ids are unique (the fit's residual
    /// covariance stays small), refuses fewer shared ids than `min_inliers`, and counts every id
    /// pair as an inlier.
    #[test]
    fn id_alignment_fits_unique_ids_and_needs_enough_of_them() {
        let a_from_b = yaw_pose(3.0, -2.0, 0.1, 0.7);
        let point = |key: u32, p: Vector3<f64>| MapPoint {
            key: MapKey(key),
            tag_id: 500 + key,
            position: p,
            covariance: Matrix3::identity() * 1e-4,
        };
        let b: Vec<MapPoint> = (0..6)
            .map(|k| {
                let f = f64::from(k);
                point(
                    k,
                    Vector3::new(f * 1.7, (f * 1.3).sin() * 4.0, -20.0 + 0.1 * f),
                )
            })
            .collect();
        let a: Vec<MapPoint> = b
            .iter()
            .map(|p| point(p.key.0 + 10, a_from_b.transform_point(&p.position)))
            .map(|mut p| {
                p.tag_id -= 10;
                p
            })
            .collect();
        let found = align_by_id(&a, &b, 3).unwrap();
        assert_eq!(found.inliers, 6);
        assert_eq!(found.matches.len(), 6);
        assert!(found.matches.iter().all(|(ka, kb)| ka.0 == kb.0 + 10));
        let err = (found.a_from_b.inverse() * a_from_b).translation.norm();
        assert!(err < 1e-9, "{err}");
        assert!(
            found
                .covariance
                .diagonal()
                .iter()
                .all(|&v| v > 0.0 && v < 1e-3)
        );
        assert!(align_by_id(&a[..2], &b, 3).is_none(), "2 shared ids < 3");
    }
}
