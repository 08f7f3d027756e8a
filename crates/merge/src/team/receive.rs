//! Receiving: packets decoded into each receiver's store, alignment of a source's map, the
//! matches and imports, and the fused terms (each source's information counted once).

use std::collections::BTreeSet;

use nalgebra::Matrix4;
use nekton_geom::chi2::CHI2_3DOF_999;
use nekton_geom::{MapKey, Pose};
use nekton_seif::PositionFusion;

use super::*;
use crate::align::{self, MapPoint, transform_jacobian};
use crate::wire::{self, LandmarkEntry};

impl Team {
    pub(super) fn receive(&mut self, j: RobotIndex, bytes: &[u8]) {
        let Ok(p) = wire::decode(bytes) else {
            self.stats.corrupt += 1;
            return;
        };
        let s = p.source;
        if s.get() >= self.n || p.sender.get() >= self.n {
            self.stats.corrupt += 1;
            return;
        }
        let r = &mut self.robots[j];
        if s == j {
            return;
        }
        r.bytes_from[s] += bytes.len();
        for e in p.landmarks {
            let newer = r.store[s].get(&e.key).is_none_or(|(v, _)| *v < p.version);
            if newer {
                r.store[s].insert(e.key, (p.version, e));
                r.dirty[s].insert(e.key);
            }
        }
    }

    pub(super) fn name(&self, j: RobotIndex, local: MapKey) -> LandmarkRef {
        name_in(&self.robots[j], j, local)
    }

    /// Aligns (if needed) and fuses what robot `j` holds of source `s`: the standing link
    /// checked ([`Team::check_link`]), an alignment attempted when due
    /// ([`Team::attempt_alignment`]), the source's new landmarks matched or imported
    /// ([`Team::place_arrivals`]), their terms fused ([`Team::terms`]) and a merge record
    /// written when one is due ([`Team::record_merge`]).
    pub(super) fn process(
        cfg: &TeamConfig,
        r: &mut RobotState,
        (j, s): (RobotIndex, RobotIndex),
        t_ns: u64,
        member: &mut dyn Member,
        out: &mut Processed,
    ) {
        let source_points = points_of(r, s);
        // A standing link is checked against the maps as they have grown: one they contradict
        // is revoked (and may be found again, or another, once the maps grow further).
        if Self::check_link(cfg, r, (j, s), t_ns, &source_points, member, out) {
            return;
        }
        let mut attempt = Self::attempt_alignment(cfg, r, (j, s), &source_points, member, out);
        let Some(link) = r.link[s] else {
            return;
        };
        let keys: Vec<MapKey> = if attempt.realigned {
            r.store[s].keys().copied().collect()
        } else {
            std::mem::take(&mut r.dirty[s]).into_iter().collect()
        };
        r.dirty[s].clear();
        let mut nav_points = attempt.nav_points.take();
        out.imported += Self::place_arrivals(cfg, r, s, &link, &keys, &mut nav_points, member);
        let fusions = Self::terms(cfg, r, s, &link, keys, member);
        out.fused += fusions
            .iter()
            .filter(|f| f.information.trace() > 0.0)
            .count();
        if !fusions.is_empty() {
            member.fuse(&fusions);
        }
        Self::record_merge(r, (j, s), t_ns, &link, &attempt, out);
    }

    /// An alignment of source `s`'s map when one is due: the first when the maps have grown
    /// enough since the last try ([`retry_alignment`]), a re-alignment when the source's map
    /// has doubled since the link. Screened on the receiver's map as the filter stands, then
    /// decided on its exact map, which must not contradict it ([`own_verdict`]); a found link
    /// replaces the standing one only when it is better ([`replaces`]). The first alignment's
    /// matches go into the fused set.
    fn attempt_alignment(
        cfg: &TeamConfig,
        r: &mut RobotState,
        (j, s): (RobotIndex, RobotIndex),
        source_points: &[MapPoint],
        member: &mut dyn Member,
        out: &mut Processed,
    ) -> Attempt {
        // Without an alignment, try again only when a map has grown enough
        // ([`retry_alignment`]).
        let sizes = (source_points.len(), member.nav_size());
        let need_align = match r.link[s] {
            None => retry_alignment(sizes, r.tried[s]),
            Some(l) => {
                cfg.method == MergeMethod::Geometric
                    && cfg.known_frames.is_none()
                    && source_points.len() >= 2 * l.source_size
            }
        };
        let mut realigned = false;
        // The receiver's map, read once (an exact solve) for the alignment and the gating below;
        // nothing changes the filter until the fusion at the end.
        let mut nav_points: Option<Vec<MapPoint>> = None;
        // Landmarks imported from this source are not evidence about it, nor are landmarks
        // this robot does not know where they are ([`informed`]).
        let evidence = |r: &RobotState, nav: &[MapPoint]| -> Vec<MapPoint> {
            nav.iter()
                .filter(|e| r.origin.get(&e.key).is_none_or(|o| o.robot != s))
                .filter(|e| informed(e))
                .copied()
                .collect()
        };
        // A re-alignment must also match as much as the current link on today's maps
        // ([`replaces`]).
        let better = |r: &RobotState, mine: &[MapPoint], l: &Link| {
            replaces(r.link[s].as_ref(), l, |x| match cfg.method {
                MergeMethod::Geometric => align::match_known(
                    mine,
                    source_points,
                    &x.me_from_source,
                    &x.covariance,
                    &cfg.align,
                )
                .len(),
                MergeMethod::Id => 0,
            })
        };
        if need_align {
            r.tried[s] = Some(sizes);
            out.tries += 1;
            // Screened on the map as the filter stands (no solve): most attempts fail (pairs
            // that do not overlap yet), and only one that succeeds pays the exact read, on
            // which the alignment is then decided as before. A screen that aligns no better
            // than the current link counts as that outcome (the source's size is noted).
            let latest: Vec<MapPoint> = member
                .nav_map_latest()
                .iter()
                .map(MapEntry::point)
                .collect();
            let screen = evidence(r, &latest);
            match Self::align_to(cfg, (j, s), &screen, source_points) {
                Some(l) if better(r, &screen, &l) => {
                    out.screened += 1;
                    nav_points = Some(member.nav_map().iter().map(MapEntry::point).collect());
                }
                Some(_) => {
                    if let Some(l) = r.link[s].as_mut() {
                        l.source_size = source_points.len();
                    }
                }
                None => {}
            }
        }
        // Set only by a screen that aligned.
        if let Some(nav) = nav_points.as_ref() {
            let mine = evidence(r, nav);
            // The own map must not contradict it either, misses counted (what the conflict
            // test of `align` cannot know: where this robot looked).
            let found = Self::align_to(cfg, (j, s), &mine, source_points).filter(|l| {
                cfg.known_frames.is_some()
                    || cfg.method != MergeMethod::Geometric
                    || !own_verdict(cfg, r, &points_of(r, j), source_points, l, member)
                        .contradicts(&cfg.align)
            });
            if let Some(link) = found {
                if better(r, &mine, &link) {
                    out.found += 1;
                    let first = r.link[s].is_none();
                    r.link[s] = Some(link);
                    realigned = !first;
                    if first {
                        // Matches found by the alignment.
                        let matches = match cfg.method {
                            MergeMethod::Id => align::match_by_id(&mine, source_points),
                            MergeMethod::Geometric => align::match_known(
                                &mine,
                                source_points,
                                &link.me_from_source,
                                &link.covariance,
                                &cfg.align,
                            ),
                        };
                        let taken: BTreeSet<MapKey> =
                            r.fused[s].values().map(|f| f.local).collect();
                        for (mine_key, src_key) in matches {
                            if taken.contains(&mine_key)
                                || r.refuted[s].contains(&(src_key, mine_key))
                            {
                                continue;
                            }
                            r.fused[s].entry(src_key).or_insert(Fused {
                                local: mine_key,
                                term: None,
                                imported: false,
                            });
                        }
                    }
                } else if let Some(l) = r.link[s].as_mut() {
                    l.source_size = source_points.len();
                }
            }
        }
        Attempt {
            tried: need_align,
            realigned,
            nav_points,
        }
    }

    /// Gives every new landmark of source `s` among `keys` its local landmark: a match, gated
    /// against the receiver's landmarks of the same tag id (read once, into `nav_points`,
    /// unless the alignment read the map already), or else an import. Returns the imports.
    fn place_arrivals(
        cfg: &TeamConfig,
        r: &mut RobotState,
        s: RobotIndex,
        link: &Link,
        keys: &[MapKey],
        nav_points: &mut Option<Vec<MapPoint>>,
        member: &mut dyn Member,
    ) -> usize {
        let mut imported = 0;
        if nav_points.is_none() {
            let tags: BTreeSet<u32> = keys
                .iter()
                .filter(|k| !r.fused[s].contains_key(k))
                .filter_map(|k| r.store[s].get(k).map(|(_, e)| e.tag_id))
                .collect();
            if !tags.is_empty() {
                *nav_points = Some(
                    member
                        .nav_map_of_tags(&tags)
                        .iter()
                        .map(MapEntry::point)
                        .collect(),
                );
            }
        }
        for &key in keys {
            if r.fused[s].contains_key(&key) {
                continue;
            }
            let Some(&(_, e)) = r.store[s].get(&key) else {
                continue;
            };
            let t = link.me_from_source;
            let Some(Term { z, cov_s, cov, .. }) = term_of(link, &e) else {
                continue;
            };
            // A landmark arriving after the alignment: gate it against the map.
            let pts = nav_points.get_or_insert_with(Vec::new);
            let taken: BTreeSet<MapKey> = r.fused[s].values().map(|f| f.local).collect();
            let candidates: Vec<MapPoint> = pts
                .iter()
                .filter(|p| p.tag_id == e.tag_id && !taken.contains(&p.key) && informed(p))
                .filter(|p| r.origin.get(&p.key).is_none_or(|o| o.robot != s))
                .filter(|p| !r.refuted[s].contains(&(key, p.key)))
                .copied()
                .collect();
            let single = [MapPoint {
                key,
                tag_id: e.tag_id,
                position: e.position,
                covariance: cov_s,
            }];
            let m = match cfg.method {
                MergeMethod::Id => align::match_by_id(&candidates, &single),
                MergeMethod::Geometric => {
                    align::match_known(&candidates, &single, &t, &link.covariance, &cfg.align)
                }
            };
            if let Some(&(mine_key, _)) = m.first() {
                r.fused[s].insert(
                    key,
                    Fused {
                        local: mine_key,
                        term: None,
                        imported: false,
                    },
                );
            } else {
                let pose = t * Pose::new(e.rotation, e.position);
                let local = member.import(e.tag_id, pose);
                r.origin.insert(local, LandmarkRef::new(s, key));
                r.fused[s].insert(
                    key,
                    Fused {
                        local,
                        term: None,
                        imported: true,
                    },
                );
                if let Some(p) = nav_points.as_mut() {
                    p.push(MapPoint {
                        key: local,
                        tag_id: e.tag_id,
                        position: z,
                        covariance: cov,
                    });
                }
                imported += 1;
            }
        }
        imported
    }

    /// The terms to fuse for source `s`'s landmarks `keys`, each one's older term taken back.
    /// A summary carries per-landmark marginals, not the cross-covariances between a source's
    /// landmarks (they share its drift and the alignment). For m such estimates with any
    /// correlation, P ⪯ m·blockdiag(P_i) (Cauchy–Schwarz), so each term on a landmark this
    /// robot has measured itself — those couple to its pose and to each other — is fused with
    /// information Λ_i / m: never more than the source knows. A landmark known only from the
    /// source couples to nothing else here and keeps its full marginal. When m changes, every
    /// coupled term is re-weighted.
    fn terms(
        cfg: &TeamConfig,
        r: &mut RobotState,
        s: RobotIndex,
        link: &Link,
        keys: Vec<MapKey>,
        member: &dyn Member,
    ) -> Vec<PositionFusion> {
        let coupled: BTreeSet<MapKey> = r.fused[s]
            .iter()
            .filter(|(_, f)| member.observed(f.local))
            .map(|(k, _)| *k)
            .collect();
        let m = if cfg.conservative {
            coupled.len().max(1)
        } else {
            1
        };
        let mut keys: BTreeSet<MapKey> = keys.into_iter().collect();
        if coupled.len() != r.coupled[s] {
            r.coupled[s] = coupled.len();
            keys.extend(coupled.iter().copied());
        }
        let mut fusions = Vec::new();
        for key in keys {
            let Some(&(_, e)) = r.store[s].get(&key) else {
                continue;
            };
            let Some(Term { z, info, .. }) = term_of(link, &e) else {
                continue;
            };
            let info = if coupled.contains(&key) {
                info / m as f64
            } else {
                info
            };
            if let Some(f) = r.fused[s].get_mut(&key) {
                if let Some((z0, l0)) = f.term {
                    fusions.push(PositionFusion {
                        key: f.local,
                        position: z0,
                        information: -l0,
                    });
                }
                fusions.push(PositionFusion {
                    key: f.local,
                    position: z,
                    information: info,
                });
                f.term = Some((z, info));
            }
        }
        fusions
    }

    /// A merge record of source `s` at the first alignment, at each re-alignment, and when the
    /// matched landmarks have grown by half since the last record (each lists all matches so
    /// far).
    fn record_merge(
        r: &mut RobotState,
        (j, s): (RobotIndex, RobotIndex),
        t_ns: u64,
        link: &Link,
        attempt: &Attempt,
        out: &mut Processed,
    ) {
        let matched = Self::recorded_pairs(r, j, s);
        let matched_now = matched.len();
        let last = r.recorded[s];
        // The first record of this pair (a record is the only place `recorded` is set).
        let first = last.is_none();
        let grew = last.is_some_and(|n| matched_now >= n + 2 && 2 * matched_now >= 3 * n);
        if (attempt.tried && (attempt.realigned || first)) || grew {
            r.recorded[s] = Some(matched_now);
            let bytes = std::mem::take(&mut r.bytes_from[s]);
            out.merges.push(MergeEvent {
                t_ns,
                receiver: j,
                source: s,
                receiver_from_source: link.me_from_source,
                covariance: link.covariance,
                matched,
                imported: r.fused[s].values().filter(|f| f.imported).count(),
                bytes,
                held: r.store[s].keys().copied().collect(),
                revoked: false,
            });
        }
    }

    /// Checks robot `j`'s standing link to source `s` against the maps as they have grown, when
    /// either the source's landmarks it holds or its own last summary has grown by a tenth
    /// since the last check ([`retry_alignment`]'s schedule): against its **own** map (its
    /// summary, its own measurements only), which the fused terms have not pulled towards the
    /// source. When the maps contradict the link ([`align::Verdict::contradicts`]) the link is
    /// revoked ([`Team::revoke`]) and `true` returned. Otherwise each match whose two
    /// landmarks the own map now puts apart (d² above χ²₃ 99.9 %, with the alignment's
    /// uncertainty, and farther apart than the miss radius) is undone: its term taken back, the
    /// source's landmark gated again, never against that landmark. Nothing for `--merge id` or
    /// known frames (no alignment to doubt).
    pub(super) fn check_link(
        cfg: &TeamConfig,
        r: &mut RobotState,
        (j, s): (RobotIndex, RobotIndex),
        t_ns: u64,
        source: &[MapPoint],
        member: &mut dyn Member,
        out: &mut Processed,
    ) -> bool {
        let Some(link) = r.link[s] else {
            return false;
        };
        if cfg.method != MergeMethod::Geometric || cfg.known_frames.is_some() {
            return false;
        }
        let sizes = (source.len(), r.store[j].len());
        if !retry_alignment(sizes, r.verified[s]) {
            return false;
        }
        r.verified[s] = Some(sizes);
        out.checked += 1;
        let own = points_of(r, j);
        let verdict = own_verdict(cfg, r, &own, source, &link, member);
        if verdict.contradicts(&cfg.align) {
            Self::revoke(r, (j, s), t_ns, &link, member, out);
            r.tried[s] = Some((source.len(), member.nav_size()));
            return true;
        }
        let own_at: BTreeMap<MapKey, &MapPoint> = own.iter().map(|p| (p.key, p)).collect();
        let source_at: BTreeMap<MapKey, &MapPoint> = source.iter().map(|p| (p.key, p)).collect();
        let refuted: Vec<MapKey> = r.fused[s]
            .iter()
            .filter(|(_, f)| !f.imported)
            .filter_map(|(k, f)| {
                let (mine, theirs) = (own_at.get(&f.local)?, source_at.get(k)?);
                let d2 = align::pair_d2(
                    mine,
                    theirs,
                    &link.me_from_source,
                    &link.covariance,
                    &cfg.align,
                )?;
                // Apart by the statistics and in space: farther than the miss radius (1 m;
                // two tags with one id lie farther apart), which two estimates of one tag
                // from overconfident, drifting filters exceed in d² but not in metres (on
                // team-8 the d² test alone undid 37 correct matches, and with 0.3 m, 32).
                let apart =
                    (mine.position - link.me_from_source.transform_point(&theirs.position)).norm();
                (d2 > CHI2_3DOF_999 && apart > cfg.align.miss_radius_m).then_some(*k)
            })
            .collect();
        let mut fusions = Vec::new();
        for k in refuted {
            if let Some(f) = r.fused[s].remove(&k) {
                fusions.extend(f.term.map(|(z0, l0)| PositionFusion {
                    key: f.local,
                    position: z0,
                    information: -l0,
                }));
                r.refuted[s].insert((k, f.local));
                r.dirty[s].insert(k);
                out.refuted += 1;
            }
        }
        if !fusions.is_empty() {
            member.fuse(&fusions);
        }
        false
    }

    /// Withdraws robot `j`'s alignment of source `s`: every term it fused of `s` is taken back
    /// (negative information, exact), each landmark it imported from `s` is kept where it has
    /// measured it itself (its own information stays; it is no longer named by `s`) or where
    /// another source's term lies on it, and retired otherwise ([`Member::retire`]); the link,
    /// its matches and refutations are forgotten, and a revocation record is written. The
    /// source's landmarks are all gated again under whatever link comes next.
    fn revoke(
        r: &mut RobotState,
        (j, s): (RobotIndex, RobotIndex),
        t_ns: u64,
        link: &Link,
        member: &mut dyn Member,
        out: &mut Processed,
    ) {
        let fused = std::mem::take(&mut r.fused[s]);
        let fusions: Vec<PositionFusion> = fused
            .values()
            .filter_map(|f| {
                f.term.map(|(z0, l0)| PositionFusion {
                    key: f.local,
                    position: z0,
                    information: -l0,
                })
            })
            .collect();
        if !fusions.is_empty() {
            member.fuse(&fusions);
        }
        for f in fused.values().filter(|f| f.imported) {
            r.origin.remove(&f.local);
            let other = r.fused.iter().find_map(|(s2, terms)| {
                terms
                    .iter()
                    .find(|(_, g)| g.local == f.local)
                    .map(|(&k2, _)| LandmarkRef::new(s2, k2))
            });
            match other {
                Some(name) => {
                    r.origin.insert(f.local, name);
                }
                None if !member.observed(f.local) => {
                    member.retire(f.local);
                    out.retired += 1;
                }
                None => {}
            }
        }
        r.link[s] = None;
        r.coupled[s] = 0;
        r.recorded[s] = None;
        r.verified[s] = None;
        r.refuted[s].clear();
        r.dirty[s] = r.store[s].keys().copied().collect();
        out.revoked += 1;
        out.merges.push(MergeEvent {
            t_ns,
            receiver: j,
            source: s,
            receiver_from_source: link.me_from_source,
            covariance: link.covariance,
            matched: Vec::new(),
            imported: 0,
            bytes: 0,
            held: Vec::new(),
            revoked: true,
        });
    }

    /// The correspondences robot `j` has established with source `s`, for a merge record: its
    /// matches (receiver side named by the robot that mapped the landmark), and the imports it
    /// has since observed itself (its detections associated to the imported landmark, so the
    /// landmark is in its own map under that key: the receiver side is `(j, local)`).
    pub(super) fn recorded_pairs(
        r: &RobotState,
        j: RobotIndex,
        s: RobotIndex,
    ) -> Vec<(LandmarkRef, LandmarkRef)> {
        r.fused[s]
            .iter()
            .filter_map(|(&k, f)| {
                if !f.imported {
                    Some((name_in(r, j, f.local), LandmarkRef::new(s, k)))
                } else if r.store[j].contains_key(&f.local) {
                    Some((LandmarkRef::new(j, f.local), LandmarkRef::new(s, k)))
                } else {
                    None
                }
            })
            .collect()
    }

    pub(super) fn align_to(
        cfg: &TeamConfig,
        (j, s): (RobotIndex, RobotIndex),
        mine: &[MapPoint],
        source: &[MapPoint],
    ) -> Option<Link> {
        if let Some(frames) = &cfg.known_frames {
            let (wj, ws) = (frames.get(j.get())?, frames.get(s.get())?);
            return Some(Link {
                me_from_source: wj.inverse() * *ws,
                covariance: Matrix4::identity() * 1e-10,
                inliers: usize::MAX,
                source_size: source.len(),
            });
        }
        let a = match cfg.method {
            MergeMethod::Geometric => align::align(mine, source, &cfg.align)?,
            MergeMethod::Id => align::align_by_id(mine, source, cfg.align.min_inliers)?,
        };
        Some(Link {
            me_from_source: a.a_from_b,
            covariance: a.covariance,
            inliers: a.inliers,
            source_size: source.len(),
        })
    }
}

/// The information a term of entry `e` adds, as the receiver sees it under `link`: position
/// z in its frame, covariance in the source's frame, covariance and information here (with
/// the alignment's uncertainty).
fn term_of(link: &Link, e: &LandmarkEntry) -> Option<Term> {
    let t = link.me_from_source;
    let z = t.transform_point(&e.position);
    let cov_s = e.information.try_inverse()?;
    let jt = transform_jacobian(&t, &e.position);
    let rot = t.rotation.to_rotation_matrix();
    let cov = symmetric(
        &(rot.matrix() * cov_s * rot.matrix().transpose() + jt * link.covariance * jt.transpose()),
    );
    let info = cov.try_inverse().map(|m| symmetric(&m))?;
    Some(Term {
        z,
        cov_s,
        cov,
        info,
    })
}

/// What an alignment attempt leaves for the rest of a slot's processing of one source.
struct Attempt {
    /// Whether an attempt was due.
    tried: bool,
    /// Whether it replaced a standing link (every term is fused again).
    realigned: bool,
    /// The receiver's map, if the attempt read it exactly (the gating reuses it).
    nav_points: Option<Vec<MapPoint>>,
}

/// What robot `r` holds of robot `i`'s map as points: the summaries it received, or for its
/// own index its own map as it last summarised it (its own measurements only).
fn points_of(r: &RobotState, i: RobotIndex) -> Vec<MapPoint> {
    r.store[i]
        .values()
        .filter_map(|(_, e)| {
            e.information.try_inverse().map(|c| MapPoint {
                key: e.key,
                tag_id: e.tag_id,
                position: e.position,
                covariance: symmetric(&c),
            })
        })
        .collect()
}

/// The largest position σ (metres, the square root of the covariance's trace) a receiver's
/// landmark may have to be matched or to count as evidence: beyond it the estimate cannot tell
/// one tag from the next tag with its id (tens of metres apart on `team-8`), and a χ² gate over
/// it passes anything. A landmark that has lost its information (an import whose source's
/// terms a revocation took back keeps the new-landmark prior, σ 100 m) would otherwise gate
/// with a tag of its id anywhere (docs/merge.md, "Revocation").
const MAX_MATCH_SIGMA_M: f64 = 10.0;

/// Whether a receiver's landmark is known well enough to match ([`MAX_MATCH_SIGMA_M`]).
fn informed(p: &MapPoint) -> bool {
    p.covariance.trace() <= MAX_MATCH_SIGMA_M * MAX_MATCH_SIGMA_M
}

/// How `link` fares against the receiver's own map `own`: matches and conflicts
/// ([`align::verify`]), and the misses, the source's landmarks it puts where the receiver's
/// camera had looked before that summary was read and the receiver mapped nothing
/// ([`Member::had_in_view`]).
fn own_verdict(
    cfg: &TeamConfig,
    r: &RobotState,
    own: &[MapPoint],
    source: &[MapPoint],
    link: &Link,
    member: &dyn Member,
) -> align::Verdict {
    let mut verdict = align::verify(
        own,
        source,
        &link.me_from_source,
        &link.covariance,
        &cfg.align,
    );
    let until = r.last_summary_ns.unwrap_or(0);
    verdict.misses =
        align::landed_apart(own, source, &link.me_from_source, cfg.align.miss_radius_m)
            .iter()
            .filter(|p| member.had_in_view(p, until))
            .count();
    verdict
}

/// Whether an alignment `found` replaces the receiver's `current` link to a source: it must
/// have more inliers than the link had when it was found, and match at least as many
/// landmarks as the link on the maps as they are now (`matches`, the same count for both,
/// taken only when the first test passes). Without the second test a false hypothesis on a
/// few reused ids outscores a count from when the maps were small and moves a whole map (seen
/// on team-8's first 500 s: 4 wrong inliers, 174° off, replaced a link that matched 7).
pub(super) fn replaces(
    current: Option<&Link>,
    found: &Link,
    matches: impl Fn(&Link) -> usize,
) -> bool {
    current.is_none_or(|x| found.inliers > x.inliers && matches(found) >= matches(x))
}

/// Whether an unaligned pair tries again: `(source landmarks held, receiver's map size)` now
/// against the last try. Only when either has grown by a tenth (at least one landmark): each
/// try reads the receiver's map exactly (O(map)) and runs RANSAC, and two robots that never
/// overlap would otherwise pay it every slot (team-8: most of a slot's time). The tries per
/// pair grow with the log of the maps, not with the slots.
pub(crate) fn retry_alignment(now: (usize, usize), last: Option<(usize, usize)>) -> bool {
    let grown = |now: usize, then: usize| now > then && 10 * now >= 11 * then;
    last.is_none_or(|(src, nav)| grown(now.0, src) || grown(now.1, nav))
}
