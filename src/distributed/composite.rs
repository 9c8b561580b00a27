//! Compositing the ranks' images, radix-k style: in each round the ranks of a group hold the same
//! piece of the image for adjacent parts of the volume; each splits its piece into one sub-piece
//! per member, sends the others theirs, and composites the sub-piece it keeps from every member in
//! front-to-back order. Binary swap is the case of pairs ([`super::partition::Partition::rounds`]);
//! one group of all ranks is direct send. Rank 0 then gathers the pieces.
//!
//! Pixels are premultiplied RGBA over no background, so compositing is the associative `over`:
//! `front + (1 − front.α)·back`, the same sum a single ray makes of the segments in both parts.

use super::comm::Communicator;
use super::partition::Partition;
use std::ops::Range;

/// The `k` near-equal sub-ranges of `r`.
fn split(r: &Range<usize>, k: usize) -> Vec<Range<usize>> {
    let n = r.len();
    (0..k).map(|i| r.start + i * n / k..r.start + (i + 1) * n / k).collect()
}

/// The pixel range rank `rank` holds after every round, out of `pixels`.
fn final_piece(rounds: &[Vec<Vec<usize>>], rank: usize, pixels: usize) -> Range<usize> {
    let mut piece = 0..pixels;
    for round in rounds {
        if let Some(g) = round.iter().find(|g| g.contains(&rank)) {
            let m = g.iter().position(|&r| r == rank).unwrap_or(0);
            piece = split(&piece, g.len()).swap_remove(m);
        }
    }
    piece
}

/// Composites `layers` (flattened RGBA, all the same length) front to back.
fn over(layers: &[&[f32]]) -> Vec<f32> {
    let mut out = vec![0.0f32; layers.first().map_or(0, |l| l.len())];
    for layer in layers {
        for (o, l) in out.chunks_exact_mut(4).zip(layer.chunks_exact(4)) {
            let t = 1.0 - o[3];
            for c in 0..4 {
                o[c] += t * l[c];
            }
        }
    }
    out
}

/// Composites every rank's image (`image`: this rank's, flattened premultiplied RGBA, `pixels`
/// pixels) in the front-to-back order `order` (ranks, nearest first); rank 0 gets the whole image,
/// the others `None`. Collective.
pub fn composite(
    comm: &dyn Communicator,
    partition: &Partition,
    order: &[usize],
    image: Vec<f32>,
    pixels: usize,
) -> Option<Vec<f32>> {
    let me = comm.rank();
    let mut depth = vec![0; order.len()];
    for (d, &r) in order.iter().enumerate() {
        depth[r] = d;
    }
    let rounds = partition.rounds();
    let (mut piece, mut buf) = (0..pixels, image);
    for round in &rounds {
        let Some(group) = round.iter().find(|g| g.contains(&me)) else { continue };
        let subs = split(&piece, group.len());
        let m = group.iter().position(|&r| r == me).unwrap_or(0);
        let local = |r: &Range<usize>| 4 * (r.start - piece.start)..4 * (r.end - piece.start);
        let others: Vec<usize> = group.iter().copied().filter(|&r| r != me).collect();
        let send =
            group.iter().zip(&subs).filter(|(&r, _)| r != me).map(|(&r, s)| (r, buf[local(s)].to_vec())).collect();
        let got = comm.exchange(send, &others);
        // Each rank's layers of this round: its own sub-piece and the others', nearest first. Every
        // member's part so far is a k-d subtree, so any rank of it gives its place in the order.
        let mine = &buf[local(&subs[m])];
        let mut layers: Vec<(usize, &[f32])> = vec![(depth[me], mine)];
        layers.extend(others.iter().zip(&got).map(|(&r, v)| (depth[r], v.as_slice())));
        layers.sort_by_key(|l| l.0);
        let layers: Vec<&[f32]> = layers.into_iter().map(|l| l.1).collect();
        buf = over(&layers);
        piece = subs[m].clone();
    }
    let others: Vec<usize> = (1..comm.size()).collect();
    if me != 0 {
        comm.exchange(vec![(0, buf)], &[]);
        return None;
    }
    let mut whole = vec![0.0f32; 4 * pixels];
    whole[4 * piece.start..4 * piece.end].copy_from_slice(&buf);
    for (r, v) in others.iter().zip(comm.exchange(Vec::new(), &others)) {
        let p = final_piece(&rounds, *r, pixels);
        whole[4 * p.start..4 * p.end].copy_from_slice(&v);
    }
    Some(whole)
}

#[cfg(test)]
mod tests {
    use super::super::comm::run_threads;
    use super::*;

    /// Layers with known colours: the composite of every rank's image equals compositing all the
    /// layers in order in one place, for binary swap and direct send.
    #[test]
    fn equals_compositing_in_one_place() {
        for ranks in [1, 2, 3, 4, 5, 8] {
            let p = Partition::new([64, 64, 64], ranks).unwrap();
            let order = p.front_to_back(|a, _| a != 1);
            let pixels = 37;
            let image = |r: usize| -> Vec<f32> {
                (0..pixels)
                    .flat_map(|i| {
                        let a = ((r * 7 + i * 3) % 10) as f32 / 12.0;
                        [a * 0.3, a * 0.5, a * (r as f32 / ranks as f32), a]
                    })
                    .collect()
            };
            let out = run_threads(ranks, |c| composite(c, &p, &order, image(c.rank()), pixels));
            let layers: Vec<Vec<f32>> = order.iter().map(|&r| image(r)).collect();
            let want = over(&layers.iter().map(|l| l.as_slice()).collect::<Vec<_>>());
            let got = out[0].as_ref().expect("rank 0 has the image");
            assert!(out[1..].iter().all(Option::is_none));
            let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(worst <= 1e-6, "{ranks} ranks: off by {worst}");
        }
    }
}
