//! The cone work of an interior-point iteration split over two threads: the assembly of the cone
//! blocks of the reduced KKT matrix and the cone parts of the solves (`W⁻² bz` with its `Gᵀ`
//! scatter, `W⁻²(G Δx - bz)`), in two halves planned once so that no entry is touched by both.
use super::{ConeBlock, Kind, SocElimination};
use crate::qp::gather::Gather;

/// The cone rows split between two threads: the first thread takes the cones before `cone` (rows
/// before `row`), the second the others, about half of the cone rows each. Valid when the two
/// halves' cone blocks of the reduced matrix land on disjoint positions and their rows on disjoint
/// columns ([`cone_split`]): the assembly and the cone parts of the solves then give the sequential
/// results bit for bit.
#[derive(Debug, Clone, Copy)]
pub(in crate::qp) struct ConeSplit {
    pub(in crate::qp) cone: usize,
    pub(in crate::qp) row: usize,
    /// First second-order-cone elimination (`soc`) of the second half.
    pub(in crate::qp) soc: usize,
    /// First entry of `cone_rows` of the second half.
    pub(in crate::qp) cone_row: usize,
}

/// Fewer cones than this stay on one thread (a hand-over costs about a microsecond).
const MIN_SPLIT_CONES: usize = 256;

/// A valid split of the cones near half of the cone rows (see [`ConeSplit`]), or `None`.
pub(in crate::qp) fn cone_split(
    cones: &[ConeBlock],
    soc: &[SocElimination],
    arows: &Gather,
    nn: (&[usize], &[usize]),
    cone_rows: &[usize],
    len: usize,
    n: usize,
) -> Option<ConeSplit> {
    if cones.len() < MIN_SPLIT_CONES {
        return None;
    }
    // Cone rows before each cone (zero rows have no cone work): split near half of them. The cones
    // come grouped by kind (all zero rows, then the nonnegative ones, then the second-order
    // cones), so the split falls inside the second-order cones.
    let mut before = Vec::with_capacity(cones.len());
    let mut count = 0;
    for c in cones {
        before.push(count);
        if c.kind != Kind::Zero {
            count += c.dim;
        }
    }
    let mut order: Vec<usize> = (1..cones.len()).collect();
    order.sort_by_key(|&c| before[c].abs_diff(count / 2));
    // Stamp of the candidate that last marked a position (first half) or a column.
    let mut pos_mark = vec![usize::MAX; len];
    let mut col_mark = vec![usize::MAX; n];
    let (nn_ptr, nn_pos) = nn;
    let positions = |c: usize, rows: std::ops::Range<usize>| {
        rows.filter(move |_| cones[c].kind == Kind::Nonneg)
            .flat_map(move |r| nn_pos[nn_ptr[r]..nn_ptr[r + 1]].iter().copied())
    };
    for (stamp, &c) in order.iter().take(64).enumerate() {
        let row = cones[c].start;
        let first_soc = soc.partition_point(|e| e.cone < c);
        let first_row = cone_rows.partition_point(|&r| r < row);
        for (ci, bl) in cones[..c].iter().enumerate() {
            for p in positions(ci, bl.start..bl.start + bl.dim) {
                pos_mark[p] = stamp;
            }
        }
        for e in &soc[..first_soc] {
            for &p in &e.pairs {
                pos_mark[p] = stamp;
            }
        }
        for &r in &cone_rows[..first_row] {
            for &col in &arows.idx[arows.ptr[r]..arows.ptr[r + 1]] {
                col_mark[col] = stamp;
            }
        }
        let clash_nn = cones[c..].iter().enumerate().any(|(i, bl)| {
            positions(c + i, bl.start..bl.start + bl.dim).any(|p| pos_mark[p] == stamp)
        });
        let clash_soc = soc[first_soc..]
            .iter()
            .any(|e| e.pairs.iter().any(|&p| pos_mark[p] == stamp));
        let clash_cols = cone_rows[first_row..].iter().any(|&r| {
            arows.idx[arows.ptr[r]..arows.ptr[r + 1]]
                .iter()
                .any(|&col| col_mark[col] == stamp)
        });
        if !(clash_nn || clash_soc || clash_cols) {
            return Some(ConeSplit {
                cone: c,
                row,
                soc: first_soc,
                cone_row: first_row,
            });
        }
    }
    None
}
