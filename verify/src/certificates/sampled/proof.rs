//! The proof of section 10: `Q = cP − (NᵀP + PN) − T NᵀPN ≻ 0` for every N of the
//! sub-boxes `(v̄, w̄, ϖ, s, v̄′, ω̄′)`, by branch and bound.
//!
//! On a sub-box B the centred form gives `N(q) = N(q_c) + Σ_j J_j Δq_j + R`: J_j any
//! matrices (here the midpoints of the interval derivatives `[∂N/∂q_j](B)`), R their
//! spread times the radii (mean value theorem, entry by entry). Q is matrix-concave
//! in N (`NᵀPN` is matrix-convex for P ⪰ 0), so Q ≻ 0 at the vertices of the affine
//! part, each with the interval remainder, proves Q ≻ 0 on B; T enters Q as the
//! interval of the sub-box's periods. Each vertex by the interval Cholesky test of
//! section 8; P ≻ 0 by the same test. A coordinate that moves N little is folded into
//! R instead of being a vertex coordinate; the enclosure depends on B alone, so the
//! proofs on one loop share it ([`Boxes`]).

use std::sync::{mpsc, Arc, Mutex};

use nalgebra::DMatrix;

use formation_core::interval::Interval;
use formation_core::interval_lanes::{add_product, add_scaled};
use formation_core::parallel::thread_count;
use formation_core::Cancel;

use super::dual::{Dual, VARS};
use super::model::SampledLoop;
use crate::bits_map::BitsMap;
use crate::certificates::cholesky::{is_positive_definite, Congruence};
use crate::control::check;

/// Sub-boxes the branch and bound may examine per proof.
pub(crate) const MAX_BOXES: usize = 40_000;
/// A live coordinate whose weight (`Σ r_m |∂N/∂q_m|` over the entries) is below this
/// fraction of the heaviest one's is folded into the remainder instead of being a
/// vertex coordinate (the dynamic loop's ω̄′ weighs about 0.4 % of ϖ).
const FOLD: f64 = 1.0 / 16.0;
/// Bisections of one sub-box at most.
pub(crate) const MAX_DEPTH: u32 = 40;

/// One failed sub-box of the branch and bound.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct FailedBox {
    /// The sub-box of p = (v̄, w̄, ϖ).
    pub p_box: [(f64, f64); 3],
    /// Its range of the fourth coordinate (period or delay).
    pub s: (f64, f64),
    /// Its depth.
    pub depth: u32,
}

/// The branch and bound's answer for one `c`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum BoxProof {
    /// `Q ≻ 0` on every sub-box.
    Proved {
        /// Sub-boxes proved.
        sub_boxes: usize,
        /// Deepest bisection.
        depth: u32,
    },
    /// A sub-box failed at the depth limit, or the budget ran out.
    Failed(FailedBox),
    /// The caller's flag stopped it.
    Cancelled,
}

/// Proves `cP − (NᵀP + PN) − T NᵀPN ≻ 0` on the loop's whole box, and P ≻ 0.
#[cfg(test)]
pub(crate) fn prove(sl: &SampledLoop, p: &DMatrix<f64>, c: f64, cancel: Option<&Cancel>) -> BoxProof {
    prove_within(sl, p, c, MAX_BOXES, cancel)
}

/// [`prove`] with at most `max_boxes` sub-boxes.
pub(crate) fn prove_within(
    sl: &SampledLoop,
    p: &DMatrix<f64>,
    c: f64,
    max_boxes: usize,
    cancel: Option<&Cancel>,
) -> BoxProof {
    prove_in(&Boxes::unshared(*sl), p, c, max_boxes, cancel)
}

/// [`prove_within`] on the loop of `boxes`, with its sub-boxes' enclosures shared.
pub(crate) fn prove_in(
    boxes: &Boxes,
    p: &DMatrix<f64>,
    c: f64,
    max_boxes: usize,
    cancel: Option<&Cancel>,
) -> BoxProof {
    let sl = &boxes.sl;
    let d = sl.dim();
    let sym: Vec<Vec<f64>> =
        (0..d).map(|i| (0..d).map(|j| 0.5 * (p[(i, j)] + p[(j, i)])).collect()).collect();
    let pi: Vec<Vec<Interval>> =
        sym.iter().map(|r| r.iter().map(|&x| Interval::point(x)).collect()).collect();
    let whole = sl.whole_box();
    let fail = |b: &[Interval; VARS], depth| {
        BoxProof::Failed(FailedBox {
            p_box: [(b[0].lo(), b[0].hi()), (b[1].lo(), b[1].hi()), (b[2].lo(), b[2].hi())],
            s: (b[3].lo(), b[3].hi()),
            depth,
        })
    };
    if p.nrows() != d || !is_positive_definite(&pi) {
        return fail(&whole, 0);
    }
    // What the branch and bound does with a sub-box depends on the box alone (with P
    // and c), so a second thread may work it out ahead of its turn: the box below the
    // one being examined on the stack (the other half of a pair, or the next box
    // pending). The depth-first order itself, and so every answer, stays the serial
    // one; only the last boxes of a failed proof are worked out in vain.
    let step_of = |b: &[Interval; VARS]| match boxes.enclosure(b) {
        Some(e) if definite_at_vertices(&sym, c, sl.periods_of(b[3]), &e) => Step::Proved,
        Some(e) => Step::Split(e.split),
        None => Step::Split((0..VARS).max_by(|&i, &j| b[i].width().total_cmp(&b[j].width())).unwrap_or(0)),
    };
    let ahead = thread_count(2) > 1;
    std::thread::scope(|scope| {
        let (to_helper, helper_in) = mpsc::channel::<[Interval; VARS]>();
        let (helper_out, from_helper) = mpsc::channel::<Step>();
        if ahead {
            let step_of = &step_of;
            scope.spawn(move || {
                for b in helper_in {
                    if helper_out.send(step_of(&b)).is_err() {
                        break;
                    }
                }
            });
        }
        let mut stack: Vec<([Interval; VARS], u32, Option<Step>)> = vec![(whole, 0u32, None)];
        let (mut done, mut deepest) = (0usize, 0u32);
        while let Some((b, depth, known)) = stack.pop() {
            if check(cancel).is_err() {
                return BoxProof::Cancelled;
            }
            done += 1;
            deepest = deepest.max(depth);
            let sent = ahead
                && known.is_none()
                && stack.last().is_some_and(|(next, _, k)| k.is_none() && to_helper.send(*next).is_ok());
            let step = known.unwrap_or_else(|| step_of(&b));
            if sent {
                // A helper that stopped leaves the box to be worked out in its turn.
                if let (Ok(s), Some(next)) = (from_helper.recv(), stack.last_mut()) {
                    next.2 = Some(s);
                }
            }
            let split = match step {
                Step::Proved => continue,
                Step::Split(k) => k,
            };
            if depth >= MAX_DEPTH || done + stack.len() >= max_boxes || b[split].width() <= 0.0 {
                return fail(&b, depth);
            }
            let (lo, hi) = b[split].bisect();
            let (mut b1, mut b2) = (b, b);
            b1[split] = lo;
            b2[split] = hi;
            stack.push((b1, depth + 1, None));
            stack.push((b2, depth + 1, None));
        }
        BoxProof::Proved { sub_boxes: done, depth: deepest }
    })
}

/// What the branch and bound does with one sub-box.
#[derive(Clone, Copy, Debug)]
enum Step {
    /// `Q ≻ 0` is proved on it.
    Proved,
    /// Not proved there: it is bisected along this coordinate.
    Split(usize),
}

/// Enclosures of N on the sub-boxes of one loop, kept for the other proofs on it:
/// they depend on the box alone (not on P or c), and the bisection, which follows
/// them, makes the same sub-boxes for every proof (the rate's, each ladder step's,
/// each component's of the ultimate bound).
pub(crate) struct Boxes {
    sl: SampledLoop,
    /// Enclosures kept at most (each a few kB).
    capacity: usize,
    kept: Mutex<BitsMap<[u64; 2 * VARS], Option<Arc<Enclosure>>>>,
}

/// Bytes of enclosures a shared [`Boxes`] keeps at most: on the dynamic loop (9 × 9,
/// about 6 kB a sub-box) 4,096 sub-boxes, more than a proof at the file's own (T, D)
/// examines.
const SHARED_BYTES: usize = 24 << 20;

impl Boxes {
    /// Enclosures shared by the proofs on `sl`.
    pub(crate) fn shared(sl: SampledLoop) -> Self {
        // W (intervals), up to VARS matrices J and the centre's N, of d × d each.
        let per_box = sl.dim() * sl.dim() * (16 + 8 * (VARS + 1));
        Boxes { sl, capacity: SHARED_BYTES / per_box.max(1), kept: Mutex::default() }
    }

    /// Enclosures computed for one proof and not kept.
    fn unshared(sl: SampledLoop) -> Self {
        Boxes { sl, capacity: 0, kept: Mutex::default() }
    }

    /// The loop.
    pub(crate) fn sampled_loop(&self) -> &SampledLoop {
        &self.sl
    }

    /// N's centred form on `b` ([`enclose`]), kept or computed (a pure function of
    /// the box, so kept and computed are the same).
    fn enclosure(&self, b: &[Interval; VARS]) -> Option<Arc<Enclosure>> {
        if self.capacity == 0 {
            return enclose(&self.sl, b).map(Arc::new);
        }
        let key: [u64; 2 * VARS] =
            std::array::from_fn(|i| if i % 2 == 0 { b[i / 2].lo() } else { b[i / 2].hi() }.to_bits());
        if let Some(e) = self.kept.lock().ok().and_then(|m| m.get(&key).cloned()) {
            return e;
        }
        let e = enclose(&self.sl, b).map(Arc::new);
        if let Ok(mut m) = self.kept.lock() {
            if m.len() < self.capacity {
                m.insert(key, e.clone());
            }
        }
        e
    }
}

/// N's centred form on one sub-box: `N(q) ∈ W + Σ_m J_m Δq_m` with `|Δq_m| ≤ r_m`
/// over the vertex coordinates m (the others folded into W).
struct Enclosure {
    /// `W = N(q_c) + Σ_j ([∂N/∂q_j](B) − J_j)[−r_j, r_j]`, plus the folded
    /// coordinates' `J_j [−r_j, r_j]`.
    w: Vec<Vec<Interval>>,
    /// Per vertex coordinate: `J_m` (row-major) and `r_m`.
    vertices: Vec<(Vec<f64>, f64)>,
    /// N at the centre of the box, in floating point (for the basis of the test).
    centre: DMatrix<f64>,
    /// The coordinate whose variation weighs most: the one to bisect.
    split: usize,
}

/// [`Enclosure`] of N on the box b; `None` when N could not be enclosed.
fn enclose(sl: &SampledLoop, b: &[Interval; VARS]) -> Option<Enclosure> {
    // Partials only in the coordinates of positive width (the kinematic loop's v̄′, ω̄′
    // and the file's own T are points): N does not vary in the others, which enter as
    // their intervals.
    let mut live = [0usize; VARS];
    let mut n = 0;
    for (k, x) in b.iter().enumerate() {
        if x.width() > 0.0 {
            live[n] = k;
            n += 1;
        }
    }
    let live = &live[..n];
    match n {
        0 => enclose_in::<0>(sl, b, live),
        1 => enclose_in::<1>(sl, b, live),
        2 => enclose_in::<2>(sl, b, live),
        3 => enclose_in::<3>(sl, b, live),
        4 => enclose_in::<4>(sl, b, live),
        5 => enclose_in::<5>(sl, b, live),
        _ => enclose_in::<VARS>(sl, b, live),
    }
}

/// [`enclose`] with partials in the `L` coordinates `live` (slot m is coordinate
/// `live[m]`).
fn enclose_in<const L: usize>(sl: &SampledLoop, b: &[Interval; VARS], live: &[usize]) -> Option<Enclosure> {
    let d = sl.dim();
    let centre: [f64; VARS] = b.map(|x| x.mid());
    let radius: [f64; L] = std::array::from_fn(|m| {
        let k = live[m];
        (b[k].hi() - centre[k]).max(centre[k] - b[k].lo()).next_up()
    });
    let mut over_at = b.map(Dual::<L>::constant);
    let mut centre_at = b.map(Dual::<0>::constant);
    for (m, &k) in live.iter().enumerate() {
        over_at[k] = Dual::var(b[k], m);
        centre_at[k] = Dual::constant(Interval::point(centre[k]));
    }
    let over = sl.n_matrix_of(over_at)?;
    let at_c = sl.n_matrix_of(centre_at)?;
    // W = N(q_c) + Σ_j ([∂N/∂q_j](B) − J_j)[−r_j, r_j], J_j the midpoints.
    let mut w = vec![vec![Interval::ZERO; d]; d];
    let mut jac = vec![vec![0.0f64; d * d]; L];
    let mut weight = [0.0f64; L];
    for (i, row) in w.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            let e = over.at(i, j);
            *x = at_c.at(i, j).v;
            for m in 0..L {
                let mid = e.d[m].mid();
                jac[m][i * d + j] = mid;
                *x += (e.d[m] - Interval::point(mid)) * Interval::new(-radius[m], radius[m]);
                weight[m] += radius[m] * e.d[m].mag();
            }
        }
    }
    let split = (0..L).max_by(|&i, &j| weight[i].total_cmp(&weight[j])).map_or(0, |m| live[m]);
    // A coordinate that moves N little is not a vertex coordinate: its affine part
    // J_m [−r_m, r_m] joins the remainder (a wider enclosure of the same set, half
    // the vertices).
    let heaviest = weight.iter().fold(0.0f64, |a, &x| a.max(x));
    let mut vertices = Vec::new();
    for (m, jm) in jac.into_iter().enumerate() {
        if weight[m] < FOLD * heaviest {
            for (i, row) in w.iter_mut().enumerate() {
                for (j, x) in row.iter_mut().enumerate() {
                    *x += Interval::point(jm[i * d + j]) * Interval::new(-radius[m], radius[m]);
                }
            }
        } else {
            vertices.push((jm, radius[m]));
        }
    }
    let centre = DMatrix::from_fn(d, d, |i, j| at_c.at(i, j).v.mid());
    Some(Enclosure { w, vertices, centre, split })
}

formation_core::wide_twin! {
    /// Whether `Q ≻ 0` is proved at every vertex of the enclosure `e` (so on its box),
    /// T ranging over `t`; `p` is P's symmetric part in floating point (the proof's P,
    /// so its products are [`Interval::scaled`], the same intervals as with point
    /// intervals). Built for FMA and AVX2 too: the outward roundings' `mul_add` inline.
    fn definite_at_vertices(p: &[Vec<f64>], c: f64, t: Interval, e: &Enclosure) -> bool = vertices_wide / vertices_body
}

#[inline(always)]
fn vertices_body(p: &[Vec<f64>], c: f64, t: Interval, e: &Enclosure) -> bool {
    let d = p.len();
    let basis = centre_basis(p, &e.centre, c, t.mid());
    // What every vertex shares: cP, and each vertex coordinate's J_m·(±r_m).
    let cp: Vec<Vec<Interval>> =
        p.iter().map(|r| r.iter().map(|&x| Interval::point(c).scaled(x)).collect()).collect();
    let terms: Vec<[Vec<Interval>; 2]> = e
        .vertices
        .iter()
        .map(|(jm, r)| {
            [-r, *r].map(|sigma| jm.iter().map(|&x| Interval::point(x) * Interval::point(sigma)).collect())
        })
        .collect();
    let (mut nv_lo, mut nv_hi) = (vec![0.0; d * d], vec![0.0; d * d]);
    let (mut pn_lo, mut pn_hi) = (vec![0.0; d * d], vec![0.0; d * d]);
    let (mut ntpn_lo, mut ntpn_hi) = (vec![0.0; d], vec![0.0; d]);
    let mut q = vec![vec![Interval::ZERO; d]; d];
    // The vertices of the affine part: ± r_m in every vertex coordinate.
    for mask in 0..(1u32 << e.vertices.len()) {
        // Plain loops, not folds: they are inlined into the FMA/AVX2 build.
        for at in 0..d * d {
            let mut v = e.w[at / d][at % d];
            for (bit, pm) in terms.iter().enumerate() {
                v += pm[(mask >> bit & 1) as usize][at];
            }
            (nv_lo[at], nv_hi[at]) = (v.lo(), v.hi());
        }
        // PN, then Q = cP − (NᵀP + PN) − T Nᵀ(PN): Q is symmetric, so its upper
        // triangle is enclosed and mirrored.
        // (PN)_ij = Σ_k P_ik N_kj in the order of k, the j of a row side by side.
        for (i, pi) in p.iter().enumerate() {
            let (lo, hi) = (&mut pn_lo[i * d..(i + 1) * d], &mut pn_hi[i * d..(i + 1) * d]);
            lo.fill(0.0);
            hi.fill(0.0);
            for (k, &pik) in pi.iter().enumerate() {
                add_scaled(lo, hi, &nv_lo[k * d..(k + 1) * d], &nv_hi[k * d..(k + 1) * d], pik);
            }
        }
        for i in 0..d {
            // (Nᵀ(PN))_ij = Σ_k N_ki (PN)_kj in the order of k, the j ≥ i side by side.
            let (lo, hi) = (&mut ntpn_lo[i..], &mut ntpn_hi[i..]);
            lo.fill(0.0);
            hi.fill(0.0);
            for k in 0..d {
                let nki = (nv_lo[k * d + i], nv_hi[k * d + i]);
                add_product(lo, hi, nki, &pn_lo[k * d + i..(k + 1) * d], &pn_hi[k * d + i..(k + 1) * d]);
            }
            for j in i..d {
                let ntpn = Interval::new(ntpn_lo[j], ntpn_hi[j]);
                let pn = |at: usize| Interval::new(pn_lo[at], pn_hi[at]);
                q[i][j] = cp[i][j] - (pn(j * d + i) + pn(i * d + j)) - t * ntpn;
                q[j][i] = q[i][j];
            }
        }
        let definite = match &basis {
            Some(s) => s.is_positive_definite(&q),
            None => is_positive_definite(&q),
        };
        if !definite {
            return false;
        }
    }
    true
}

/// The basis in which the vertices' Q are tested: `S = L⁻ᵀ` for the float
/// `Q(N(q_c)) = LLᵀ` at the box centre ([`Congruence`]: Q ≻ 0 exactly when SᵀQS ≻ 0,
/// and SᵀQS ≈ I near the centre whatever the scales of the modes). `None` when the
/// float Q there is not positive definite (then the plain test runs, and fails).
fn centre_basis(p: &[Vec<f64>], n: &DMatrix<f64>, c: f64, t: f64) -> Option<Congruence> {
    let d = p.len();
    let p = nalgebra::DMatrix::from_fn(d, d, |i, j| p[i][j]);
    let pn = &p * n;
    let q = &p * c - (pn.transpose() + &pn) - n.transpose() * &pn * t;
    Congruence::of(
        &(0..d).map(|i| (0..d).map(|j| 0.5 * (q[(i, j)] + q[(j, i)])).collect()).collect::<Vec<_>>(),
    )
}
