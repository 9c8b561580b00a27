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

/// A rectangle of pixels `[x0, x1) × [y0, y1)` outside which a rank's image is transparent (its
/// part's projection, or the union of those of the ranks whose images it holds composited).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Rect {
    fn union(self, o: Rect) -> Rect {
        Rect { x0: self.x0.min(o.x0), y0: self.y0.min(o.y0), x1: self.x1.max(o.x1), y1: self.y1.max(o.y1) }
    }
}

/// The pixels of `range` (indices into a `width`-wide image) inside `rect`, as runs of indices.
fn runs(range: &Range<usize>, rect: Rect, width: usize) -> impl Iterator<Item = Range<usize>> + '_ {
    let rows = if range.is_empty() { 0..0 } else { range.start / width..(range.end - 1) / width + 1 };
    let (y0, y1) = ((rect.y0 as usize).max(rows.start), (rect.y1 as usize).min(rows.end));
    (y0..y1.max(y0)).filter_map(move |y| {
        let row = y * width;
        let run = (row + rect.x0 as usize).max(range.start)..(row + rect.x1 as usize).min(range.end);
        (!run.is_empty()).then_some(run)
    })
}

/// The RGBA values of `buf` (which holds the pixels from `first` on) at `runs`, packed.
fn pack(buf: &[f32], first: usize, runs: impl Iterator<Item = Range<usize>>) -> Vec<f32> {
    let mut out = Vec::new();
    for r in runs {
        out.extend_from_slice(&buf[4 * (r.start - first)..4 * (r.end - first)]);
    }
    out
}

/// Composites packed `layer` (the values at `runs`) behind what `acc` (the pixels from `first` on)
/// holds there.
fn over_runs(acc: &mut [f32], first: usize, layer: &[f32], runs: impl Iterator<Item = Range<usize>>) {
    let mut k = 0;
    for r in runs {
        let span = &mut acc[4 * (r.start - first)..4 * (r.end - first)];
        for (o, l) in span.chunks_exact_mut(4).zip(layer[k..].chunks_exact(4)) {
            let t = 1.0 - o[3];
            for c in 0..4 {
                o[c] += t * l[c];
            }
        }
        k += span.len();
    }
}

/// Composites every rank's image (`image`: this rank's, flattened premultiplied RGBA, `width`
/// pixels wide) in the front-to-back order `order` (ranks, nearest first); rank 0 gets the whole
/// image, the others `None`. `rects[r]` bounds what rank `r`'s image shows: only the pixels inside
/// the rectangles are sent and composited (every rank knows every rectangle, so none is sent).
/// Collective.
pub fn composite(
    comm: &dyn Communicator,
    partition: &Partition,
    order: &[usize],
    image: Vec<f32>,
    width: usize,
    rects: &[Rect],
) -> Option<Vec<f32>> {
    let me = comm.rank();
    let pixels = image.len() / 4;
    let mut depth = vec![0; order.len()];
    for (d, &r) in order.iter().enumerate() {
        depth[r] = d;
    }
    let rounds = partition.rounds();
    let mut covered = rects.to_vec();
    let (mut piece, mut buf) = (0..pixels, image);
    for round in &rounds {
        let Some(group) = round.iter().find(|g| g.contains(&me)) else { continue };
        let subs = split(&piece, group.len());
        let m = group.iter().position(|&r| r == me).unwrap_or(0);
        let others: Vec<usize> = group.iter().copied().filter(|&r| r != me).collect();
        let send = group
            .iter()
            .zip(&subs)
            .filter(|(&r, _)| r != me)
            .map(|(&r, s)| (r, pack(&buf, piece.start, runs(s, covered[me], width))))
            .collect();
        let got = comm.exchange(send, &others);
        // Each rank's layer of this round, nearest first: its own sub-piece and the others'. Every
        // member's part so far is a k-d subtree, so any rank of it gives its place in the order.
        let mine = &subs[m];
        let own = pack(&buf, piece.start, runs(mine, covered[me], width));
        let mut layers: Vec<(usize, usize, &[f32])> = vec![(depth[me], me, &own)];
        layers.extend(others.iter().zip(&got).map(|(&r, v)| (depth[r], r, v.as_slice())));
        layers.sort_by_key(|l| l.0);
        let mut acc = vec![0.0f32; 4 * mine.len()];
        for (_, r, layer) in layers {
            over_runs(&mut acc, mine.start, layer, runs(mine, covered[r], width));
        }
        (buf, piece) = (acc, mine.clone());
        // What each group of the round now holds composited: the union of its members' rectangles.
        for g in round {
            let union = g.iter().map(|&r| covered[r]).reduce(Rect::union).expect("groups are not empty");
            for &r in g {
                covered[r] = union;
            }
        }
    }
    let others: Vec<usize> = (1..comm.size()).collect();
    if me != 0 {
        comm.exchange(vec![(0, pack(&buf, piece.start, runs(&piece, covered[me], width)))], &[]);
        return None;
    }
    let mut whole = vec![0.0f32; 4 * pixels];
    whole[4 * piece.start..4 * piece.end].copy_from_slice(&buf);
    for (&r, v) in others.iter().zip(comm.exchange(Vec::new(), &others)) {
        let p = final_piece(&rounds, r, pixels);
        over_runs(&mut whole, 0, &v, runs(&p, covered[r], width));
    }
    Some(whole)
}

#[cfg(test)]
mod tests {
    use super::super::comm::run_threads;
    use super::*;

    /// Layers with known colours, each transparent outside its rank's rectangle: the composite
    /// of every rank's image equals compositing all the layers in order in one place, for binary
    /// swap and direct send.
    #[test]
    fn equals_compositing_in_one_place() {
        let (w, h) = (7usize, 6usize);
        for ranks in [1, 2, 3, 4, 5, 8] {
            let p = Partition::new([64, 64, 64], ranks).unwrap();
            let order = p.front_to_back(|a, _| a != 1);
            let rects: Vec<Rect> =
                (0..ranks as u32).map(|r| Rect { x0: r % 3, y0: r % 2, x1: 7 - r % 2, y1: 6 - r % 3 }).collect();
            let image = |r: usize| -> Vec<f32> {
                let rc = rects[r];
                (0..w * h)
                    .flat_map(|i| {
                        let (x, y) = ((i % w) as u32, (i / w) as u32);
                        let inside = rc.x0 <= x && x < rc.x1 && rc.y0 <= y && y < rc.y1;
                        let a = if inside { ((r * 7 + i * 3) % 10) as f32 / 12.0 } else { 0.0 };
                        [a * 0.3, a * 0.5, a * (r as f32 / ranks as f32), a]
                    })
                    .collect()
            };
            let out = run_threads(ranks, |c| composite(c, &p, &order, image(c.rank()), w, &rects));
            let mut want = vec![0.0f32; 4 * w * h];
            for &r in &order {
                over_runs(&mut want, 0, &image(r), std::iter::once(0..w * h));
            }
            let got = out[0].as_ref().expect("rank 0 has the image");
            assert!(out[1..].iter().all(Option::is_none));
            let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(worst <= 1e-6, "{ranks} ranks: off by {worst}");
            assert!(want.iter().any(|&v| v > 0.0));
        }
    }

    #[test]
    fn runs_are_a_range_inside_a_rectangle() {
        let rect = Rect { x0: 2, y0: 1, x1: 5, y1: 3 };
        let got: Vec<_> = runs(&(9..20), rect, 7).collect();
        // Row 1 is pixels 7..14 (inside: 9..12), row 2 is 14..21 (inside: 16..19).
        assert_eq!(got, vec![9..12, 16..19]);
        assert_eq!(runs(&(0..5), rect, 7).count(), 0);
    }
}
