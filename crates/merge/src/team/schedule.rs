//! Scheduling: what each robot sends on a slot (its credit on the modem's byte rate, which
//! landmarks and to whom, relays), the packets on the wire, and fault injection.

use super::*;
use crate::topology::Slot;
use crate::wire::{self, LandmarkEntry, Packet};

/// Slots after which an unchanged landmark is sent again on a link (no acknowledgements:
/// a lost packet is repaired by the next refresh).
const REFRESH_SLOTS: usize = 15;

/// A small deterministic hash for fault injection.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

impl Team {
    /// Stores robot `i`'s new summary (its own map, read when due) as a new version.
    pub(super) fn refresh_summary(&mut self, i: RobotIndex, t_ns: u64, own_map: Vec<MapEntry>) {
        let r = &mut self.robots[i];
        r.last_summary_ns = Some(t_ns);
        r.last_summary_landmarks = own_map.len();
        r.version += 1;
        let version = r.version;
        for e in own_map {
            let sigma = e.position_cov.trace().max(0.0).sqrt();
            if e.key.0 > u32::from(u16::MAX)
                || e.tag_id > u32::from(u16::MAX)
                || sigma > self.cfg.max_sigma_m
            {
                continue;
            }
            let Some(information) = symmetric(&e.position_cov).try_inverse() else {
                continue;
            };
            let information = symmetric(&information);
            if information.cholesky().is_none() {
                continue;
            }
            let entry = LandmarkEntry {
                key: e.key,
                tag_id: e.tag_id,
                position: e.pose.translation,
                rotation: e.pose.rotation,
                information,
            };
            r.store[i].insert(e.key, (version, entry));
        }
    }

    /// The entries robot `i` would put on the link to `j` next, most urgent first, all of one
    /// source and version (a packet carries one version).
    pub(super) fn choose(
        &self,
        i: RobotIndex,
        j: RobotIndex,
        max_entries: usize,
    ) -> Option<(RobotIndex, u32, Vec<LandmarkEntry>)> {
        let r = &self.robots[i];
        // Own summary first at equal priority, then oldest sent, then key.
        let mut ranked: Vec<(u8, usize, usize, RobotIndex, MapKey, u32)> = Vec::new();
        for s in self.robots() {
            if s == j {
                continue;
            }
            for (&key, (version, e)) in &r.store[s] {
                let sent = r.sent[j].get(&LandmarkRef::new(s, key));
                let pr = match sent {
                    None => 0,
                    Some(x)
                        if x.version < *version
                            && (e.information.trace() > 1.2 * x.trace
                                || (e.position - x.position).norm() > 0.01) =>
                    {
                        1
                    }
                    Some(x) if self.slot_index >= x.slot + REFRESH_SLOTS => 2,
                    Some(_) => continue,
                };
                ranked.push((
                    pr,
                    usize::from(s != i),
                    sent.map_or(0, |x| x.slot),
                    s,
                    key,
                    *version,
                ));
            }
        }
        ranked.sort_unstable();
        let &(pr0, _, _, s0, _, v0) = ranked.first()?;
        let entries: Vec<LandmarkEntry> = ranked
            .iter()
            .filter(|x| x.3 == s0 && x.5 == v0 && x.0 <= pr0.max(1))
            .take(max_entries)
            .map(|x| r.store[s0][&x.4].1)
            .collect();
        if entries.is_empty() {
            return None;
        }
        Some((s0, v0, entries))
    }

    /// Robot `i`'s packets of the slot: its modem credit spent on its neighbours in turn.
    /// Every packet is returned with whether the slot's link delivers it; the delivered ones
    /// carry the fault injection's corruption.
    pub(super) fn transmit(&mut self, i: RobotIndex, slot: &Slot, dt_s: f64) -> Vec<Outgoing> {
        let mut out = Vec::new();
        let max_bytes = self.cfg.max_message_bytes;
        let per_packet = wire::entries_per_packet(max_bytes);
        if per_packet == 0 {
            return out;
        }
        let cap = 2.0 * max_bytes as f64;
        {
            let r = &mut self.robots[i];
            r.credit = (r.credit + self.cfg.bandwidth_bps / 8.0 * dt_s).min(cap);
        }
        let neighbours: Vec<RobotIndex> = self
            .robots()
            .filter(|&j| j != i)
            .filter(|&j| {
                slot.link(i, j)
                    .is_some_and(|l| l.strength >= self.cfg.min_strength)
            })
            .collect();
        if neighbours.is_empty() {
            return out;
        }
        let start = self.robots[i].next_neighbour;
        let mut idle = 0;
        let mut k = 0;
        while idle < neighbours.len() {
            let j = neighbours[(start + k) % neighbours.len()];
            k += 1;
            let min_len = (wire::HEADER_BYTES + wire::ENTRY_BYTES) as f64;
            if self.robots[i].credit < min_len {
                break;
            }
            // Credit is a byte budget of at least `min_len` here: flooring it to whole bytes
            // is the intent.
            #[allow(clippy::cast_possible_truncation)]
            let affordable = ((self.robots[i].credit as usize).saturating_sub(wire::HEADER_BYTES)
                / wire::ENTRY_BYTES)
                .min(per_packet);
            let Some((source, version, entries)) = self.choose(i, j, affordable) else {
                idle += 1;
                continue;
            };
            idle = 0;
            let r = &mut self.robots[i];
            let packet = Packet {
                sender: i,
                source,
                version,
                seq: r.seq,
                part: 0,
                parts: 1,
                landmarks: entries.clone(),
            };
            r.seq = r.seq.wrapping_add(1);
            let Ok(mut bytes) = wire::encode(&packet) else {
                // Cannot happen for entries the summary admitted; skip them on this link.
                for e in &entries {
                    r.sent[j].insert(
                        LandmarkRef::new(source, e.key),
                        Sent {
                            version,
                            trace: f64::INFINITY,
                            position: e.position,
                            slot: self.slot_index,
                        },
                    );
                }
                continue;
            };
            r.credit -= bytes.len() as f64;
            for e in &entries {
                r.sent[j].insert(
                    LandmarkRef::new(source, e.key),
                    Sent {
                        version,
                        trace: e.information.trace(),
                        position: e.position,
                        slot: self.slot_index + 1,
                    },
                );
            }
            let delivered = slot.link(i, j).is_some_and(|l| l.delivered);
            self.comm.push(CommEvent {
                t_ns: slot.t_ns,
                from: i,
                to: j,
                bytes: bytes.len(),
                kind: if source == i {
                    PacketKind::Map
                } else {
                    PacketKind::Relay
                },
                delivered,
            });
            self.stats.sent += 1;
            self.stats.bytes += bytes.len();
            if delivered {
                self.stats.delivered += 1;
                let h = mix(self.cfg.seed
                    ^ mix((slot.t_ns << 8)
                        ^ (u64::from(i.byte()) << 4)
                        ^ u64::from(j.byte())
                        ^ u64::from(packet.seq) << 32));
                if self.cfg.corruption_rate > 0.0
                    && (h >> 11) as f64 / (1u64 << 53) as f64 >= 1.0 - self.cfg.corruption_rate
                {
                    // A hash: keeping its low bits (all of them on 64-bit targets) is the intent.
                    #[allow(clippy::cast_possible_truncation)]
                    let at = (h as usize) % bytes.len();
                    bytes[at] ^= 0x5A;
                }
            }
            out.push(Outgoing {
                to: j,
                bytes,
                delivered,
            });
            if neighbours.len() == 1 && self.robots[i].credit < min_len {
                break;
            }
        }
        self.robots[i].next_neighbour = (start + k) % neighbours.len();
        out
    }
}
