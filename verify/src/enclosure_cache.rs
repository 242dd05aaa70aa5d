//! One evaluation of each box of a path for all of `verify`'s claims.
//!
//! `assumption1.regular`, `formation.sanity` and the path bounds of the certificates
//! (docs/theory.md section 9) each bisect s_range at midpoints, so they meet the same
//! boxes of s, and each evaluates a robot's path enclosure there (orders 3, 3 and 2).
//! [`SharedEnclosure`] remembers what it evaluated by box. A request it has already
//! answered is answered again from memory; one for fewer orders is answered from an
//! evaluation of more when the path's evaluations nest
//! ([`IntervalPath::orders_nest`]): the same bits as evaluating it afresh, so no
//! claim's result depends on which claim came first or on the thread count.

use std::fmt;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use formation_core::enclosure::{IntervalPath, IntervalPaths, Smoothness};
use formation_core::interval::Interval;

use crate::bits_map::BitsMap;

/// The most entries a path's evaluation fills ([`IntervalPath::eval_interval`]).
const ENTRIES: usize = 4;

/// Paths' boxes remembered over all the paths of one problem (≈ 140 bytes each; a
/// family's box counts once per member): beyond it, new boxes are evaluated and not
/// remembered.
const CAPACITY: usize = 1 << 17;

/// One remembered evaluation: `len` entries of `out` written, and the flag.
#[derive(Clone, Copy)]
struct Known {
    len: u8,
    out: [[Interval; 2]; ENTRIES],
    flag: Smoothness,
}

/// Evaluations by box, each for every member of a family (one for a lone path).
type Boxes = BitsMap<(u64, u64), Arc<[Known]>>;

/// The remembered boxes of one family of paths ([`IntervalPath::family`]): a box any
/// member asks for is evaluated for all of them.
pub(crate) struct FamilyBoxes {
    paths: Arc<dyn IntervalPaths>,
    boxes: Mutex<Boxes>,
}

impl FamilyBoxes {
    /// The boxes of `paths`, none yet.
    pub(crate) fn new(paths: Arc<dyn IntervalPaths>) -> Arc<FamilyBoxes> {
        Arc::new(FamilyBoxes { paths, boxes: Mutex::default() })
    }
}

/// Where a path's evaluations come from and are remembered.
enum Source {
    /// Its own evaluations.
    Own(Mutex<Boxes>),
    /// Its family's, as member `k`.
    Family(Arc<FamilyBoxes>, usize),
}

/// A path enclosure that evaluates each box once ([`crate::enclosure_cache`]).
pub(crate) struct SharedEnclosure {
    inner: Arc<dyn IntervalPath>,
    nest: bool,
    source: Source,
    /// Boxes remembered by every path of the problem, against [`CAPACITY`].
    used: Arc<AtomicUsize>,
}

impl fmt::Debug for SharedEnclosure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let member = match &self.source {
            Source::Own(_) => None,
            Source::Family(_, k) => Some(*k),
        };
        f.debug_struct("SharedEnclosure")
            .field("inner", &self.inner)
            .field("nest", &self.nest)
            .field("member", &member)
            .finish()
    }
}

/// Locks a memo: a panic elsewhere cannot leave a half-written entry (inserts are whole).
fn lock(boxes: &Mutex<Boxes>) -> MutexGuard<'_, Boxes> {
    boxes.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl SharedEnclosure {
    /// Remembers `inner`'s evaluations, counting them in `used` (shared by a
    /// problem's paths).
    pub(crate) fn new(inner: Arc<dyn IntervalPath>, used: Arc<AtomicUsize>) -> SharedEnclosure {
        let nest = inner.orders_nest();
        SharedEnclosure { inner, nest, source: Source::Own(Mutex::default()), used }
    }

    /// Member `k` of `family`, whose answers are `inner`'s bit for bit
    /// ([`IntervalPath::family`]): a box is evaluated once for every member.
    pub(crate) fn member(
        inner: Arc<dyn IntervalPath>,
        family: Arc<FamilyBoxes>,
        k: usize,
        used: Arc<AtomicUsize>,
    ) -> SharedEnclosure {
        let nest = inner.orders_nest();
        SharedEnclosure { inner, nest, source: Source::Family(family, k), used }
    }

    /// The answer to a request for `out.len()` entries from a remembered evaluation,
    /// if it gives the same bits as a fresh one: the same request, or more orders of
    /// a path whose orders nest that were smooth (then fewer are smooth too).
    fn recall(&self, known: &Known, out: &mut [[Interval; 2]]) -> Option<Smoothness> {
        let m = out.len();
        let len = usize::from(known.len);
        let flag = if len == m {
            known.flag
        } else if self.nest && len > m && known.flag.is_smooth() {
            Smoothness::Smooth
        } else {
            return None;
        };
        out.copy_from_slice(&known.out[..m]);
        Some(flag)
    }

    /// The memo and this path's index in its entries.
    fn memo(&self) -> (&Mutex<Boxes>, usize) {
        match &self.source {
            Source::Own(boxes) => (boxes, 0),
            Source::Family(f, k) => (&f.boxes, *k),
        }
    }

    /// Evaluates `len` entries on `s`: this path's own, or every member's.
    fn evaluate(&self, s: Interval, len: usize) -> Arc<[Known]> {
        let known = |out: &[[Interval; 2]], flag| {
            let mut k = Known { len: len as u8, out: [[Interval::NAI; 2]; ENTRIES], flag };
            k.out[..len].copy_from_slice(out);
            k
        };
        match &self.source {
            Source::Own(_) => {
                let mut out = [[Interval::NAI; 2]; ENTRIES];
                let flag = self.inner.eval_interval(s, &mut out[..len]);
                Arc::new([known(&out[..len], flag)])
            }
            Source::Family(f, _) => {
                let n = f.paths.members();
                let mut out = vec![[Interval::NAI; 2]; n * len];
                let mut flags = vec![Smoothness::Smooth; n];
                f.paths.eval_interval_all(s, len, &mut out, &mut flags);
                out.chunks_exact(len.max(1)).zip(flags).map(|(o, flag)| known(o, flag)).collect()
            }
        }
    }
}

impl IntervalPath for SharedEnclosure {
    fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
        let m = out.len();
        if m == 0 || m > ENTRIES {
            return self.inner.eval_interval(s, out);
        }
        let key = (s.lo().to_bits(), s.hi().to_bits());
        let (memo, k) = self.memo();
        if let Some(flag) = lock(memo).get(&key).and_then(|all| self.recall(all.get(k)?, out)) {
            return flag;
        }
        // Where orders nest, evaluate all of them on a box: the claims that meet it
        // later ask for up to order 3 (a request that the flag of order 3 cannot
        // answer is evaluated as asked). A point, a Taylor form's centre, is asked for
        // one order less ([`crate::claims`]' parts): evaluated as asked.
        let len = if self.nest && s.lo() != s.hi() { ENTRIES } else { m };
        // Once the memo is full nothing new is kept: the other members' entries
        // would be evaluated in vain.
        if self.used.load(Ordering::Relaxed) >= CAPACITY {
            return self.inner.eval_interval(s, out);
        }
        let all = self.evaluate(s, len);
        let flag = match all.get(k).and_then(|known| self.recall(known, out)) {
            Some(flag) => flag,
            None => self.inner.eval_interval(s, out),
        };
        let mut boxes = lock(memo);
        let fresh = !boxes.contains_key(&key);
        if !fresh || self.used.fetch_add(all.len(), Ordering::Relaxed) < CAPACITY {
            boxes.insert(key, all);
        }
        flag
    }

    fn orders_nest(&self) -> bool {
        self.nest
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::smoothness::Singularity;
    use proptest::prelude::*;
    use std::sync::atomic::AtomicU64;

    /// A path whose evaluations nest, with a flag that depends on the orders asked
    /// for (order 3 is not smooth where `s` reaches below 0), counting evaluations.
    #[derive(Debug, Default)]
    struct Counted {
        nest: bool,
        calls: AtomicU64,
    }

    impl IntervalPath for Counted {
        fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
            self.calls.fetch_add(1, Ordering::Relaxed);
            let mut p = Interval::ONE;
            for o in out.iter_mut() {
                *o = [p, s.sin() * p];
                p = p * s + 1.0;
            }
            if out.len() == ENTRIES && s.lo() < 0.0 {
                return Smoothness::NotSmooth(Singularity::Undefined);
            }
            Smoothness::Smooth
        }
        fn orders_nest(&self) -> bool {
            self.nest
        }
    }

    fn shared(nest: bool) -> (Arc<Counted>, SharedEnclosure) {
        let inner = Arc::new(Counted { nest, calls: AtomicU64::new(0) });
        let s = SharedEnclosure::new(inner.clone(), Arc::new(AtomicUsize::new(0)));
        (inner, s)
    }

    fn bits(out: &[[Interval; 2]]) -> Vec<u64> {
        out.iter().flatten().flat_map(|x| [x.lo().to_bits(), x.hi().to_bits()]).collect()
    }

    /// `m` entries of `cached` on `s` are `fresh`'s, bits and flag.
    fn same_answer(
        fresh: &dyn IntervalPath,
        cached: &dyn IntervalPath,
        s: Interval,
        m: usize,
    ) -> Result<(), TestCaseError> {
        let mut want = vec![[Interval::ZERO; 2]; m];
        let mut got = vec![[Interval::ZERO; 2]; m];
        let f = fresh.eval_interval(s, &mut want);
        let g = cached.eval_interval(s, &mut got);
        prop_assert_eq!(f, g);
        prop_assert_eq!(bits(&want), bits(&got));
        Ok(())
    }

    /// A box of s, straddling 0 or not, point boxes included.
    fn a_box() -> impl Strategy<Value = Interval> {
        (-2.0f64..2.0, prop_oneof![Just(0.0), 0.0f64..1.0]).prop_map(|(a, w)| Interval::new(a, a + w))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Any sequence of requests gets the bits and flags of fresh evaluations.
        #[test]
        fn answers_are_fresh_evaluations(
            boxes in prop::collection::vec(a_box(), 1..6),
            requests in prop::collection::vec((0usize..6, 0usize..6), 1..40),
            nest in any::<bool>(),
        ) {
            let (fresh, cached) = shared(nest);
            for (b, m) in requests {
                let s = boxes[b % boxes.len()];
                same_answer(fresh.as_ref(), &cached, s, m)?;
            }
        }
    }

    /// Members of one family: `Counted` paths scaled by 1, 2, …, evaluated together
    /// (each member's answer is its own path's), counting joint evaluations.
    #[derive(Debug)]
    struct Family {
        paths: Vec<Arc<Scaled>>,
        calls: AtomicU64,
    }

    /// A [`Counted`] path times a constant.
    #[derive(Debug)]
    struct Scaled(Counted, f64);

    impl IntervalPath for Scaled {
        fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
            let flag = self.0.eval_interval(s, out);
            for o in out.iter_mut().flatten() {
                *o *= Interval::point(self.1);
            }
            flag
        }
        fn orders_nest(&self) -> bool {
            self.0.nest
        }
    }

    impl IntervalPaths for Family {
        fn members(&self) -> usize {
            self.paths.len()
        }
        fn eval_interval_all(
            &self,
            s: Interval,
            m: usize,
            out: &mut [[Interval; 2]],
            flags: &mut [Smoothness],
        ) {
            self.calls.fetch_add(1, Ordering::Relaxed);
            for ((p, o), f) in self.paths.iter().zip(out.chunks_exact_mut(m.max(1))).zip(flags.iter_mut()) {
                *f = p.eval_interval(s, &mut o[..m]);
            }
        }
    }

    /// Three members of one family, each with its own fresh twin.
    fn family(nest: bool) -> (Arc<Family>, Vec<(Scaled, SharedEnclosure)>) {
        let scaled = |k: usize| Scaled(Counted { nest, calls: AtomicU64::new(0) }, (k + 1) as f64);
        let f = Arc::new(Family {
            paths: (0..3).map(|k| Arc::new(scaled(k))).collect(),
            calls: AtomicU64::new(0),
        });
        let boxes = FamilyBoxes::new(f.clone());
        let used = Arc::new(AtomicUsize::new(0));
        let members = (0..3)
            .map(|k| {
                let inner = f.paths[k].clone() as Arc<dyn IntervalPath>;
                (scaled(k), SharedEnclosure::member(inner, boxes.clone(), k, used.clone()))
            })
            .collect();
        (f, members)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Requests from any member, in any order, get the bits and flags of that
        /// member's fresh evaluations.
        #[test]
        fn members_answers_are_their_fresh_evaluations(
            boxes in prop::collection::vec(a_box(), 1..6),
            requests in prop::collection::vec((0usize..3, 0usize..6, 0usize..6), 1..40),
            nest in any::<bool>(),
        ) {
            let (_, members) = family(nest);
            for (k, b, m) in requests {
                let s = boxes[b % boxes.len()];
                let (fresh, cached) = &members[k];
                same_answer(fresh, cached, s, m)?;
            }
        }
    }

    #[test]
    fn a_box_one_member_asks_for_is_evaluated_for_all() {
        let (f, members) = family(true);
        let mut out = [[Interval::ZERO; 2]; 3];
        let s = Interval::new(0.5, 0.75);
        for (_, cached) in &members {
            let _ = cached.eval_interval(s, &mut out);
        }
        assert_eq!(f.calls.load(Ordering::Relaxed), 1);
        // A point is evaluated as asked, for all: a request for more orders evaluates again.
        let p = Interval::point(0.5);
        let _ = members[0].1.eval_interval(p, &mut out[..2]);
        let _ = members[2].1.eval_interval(p, &mut out[..2]);
        let _ = members[1].1.eval_interval(p, &mut out);
        assert_eq!(f.calls.load(Ordering::Relaxed), 3);
    }

    #[test]
    fn fewer_orders_come_from_more_only_where_they_nest_and_are_smooth() {
        let s = Interval::new(0.5, 0.75);
        for nest in [true, false] {
            let (inner, cached) = shared(nest);
            let mut out = [[Interval::ZERO; 2]; 3];
            let _ = cached.eval_interval(s, &mut out);
            let _ = cached.eval_interval(s, &mut out[..2]);
            let _ = cached.eval_interval(s, &mut out);
            // Nesting: one evaluation of order 3 answers all three; otherwise each
            // request is evaluated once (the third is the first again).
            let calls = inner.calls.load(Ordering::Relaxed);
            assert_eq!(calls, if nest { 1 } else { 3 }, "nest = {nest}");
        }
        // Order 3 not smooth: a request for order 2 is evaluated as asked.
        let (inner, cached) = shared(true);
        let mut out = [[Interval::ZERO; 2]; 3];
        assert!(cached.eval_interval(Interval::new(-0.5, 0.5), &mut out).is_smooth());
        assert_eq!(inner.calls.load(Ordering::Relaxed), 2);
        let mut four = [[Interval::ZERO; 2]; 4];
        assert!(!cached.eval_interval(Interval::new(-0.5, 0.5), &mut four).is_smooth());
        assert_eq!(inner.calls.load(Ordering::Relaxed), 2);
    }

    #[test]
    fn beyond_the_capacity_boxes_are_evaluated_and_not_remembered() {
        let inner = Arc::new(Counted { nest: true, calls: AtomicU64::new(0) });
        let cached = SharedEnclosure::new(inner.clone(), Arc::new(AtomicUsize::new(CAPACITY - 1)));
        let mut out = [[Interval::ZERO; 2]; 4];
        for _ in 0..2 {
            let _ = cached.eval_interval(Interval::point(1.0), &mut out);
            let _ = cached.eval_interval(Interval::point(2.0), &mut out);
        }
        // The first box took the last place; the second is evaluated each time.
        assert_eq!(inner.calls.load(Ordering::Relaxed), 3);
    }
}
