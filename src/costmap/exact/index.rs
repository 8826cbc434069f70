//! Which discretized states the search has seen, kept small enough to
//! stay in cache. A state is needed in full only while it waits in the
//! queue: once expanded, every later arrival at it costs more than its
//! cost (each edge plays at least one frame), so all the search must
//! remember of it is one bit, "closed". The index is therefore two bits
//! per state (seen, closed) in pages (one node's states over a square of
//! lattice cells, every heading bin), found through a dense page table
//! over the lattice the search can reach, and the queue, whose entries
//! carry the arrivals' poses. No state's best cost is kept: the queue is
//! taken cheapest first, and of a state's entries at the cost it is taken
//! at, the one with the least pose is kept.
//!
//! That rule (least cost, then least pose, never "first come") is what
//! makes the search's answer a function of the request alone: not of the
//! order arrivals come in, so not of threads, and not of the order in
//! which a goal-directed search (`super::goal`) visits states.
//!
//! # An agent that tires
//! Its reserve is a dimension of the state, compared, not keyed: of a
//! state's entries at the cost it is taken at, the one with the most
//! reserve is kept (then the least pose), and closing it keeps its
//! reserve's level ([`Endurance::level`]) in a byte beside the bits. A
//! later arrival there, costlier, is dropped unless it brings a higher
//! level: one that is no cheaper and has no more reserve can do nothing
//! the expanded one could not. So an agent that never tires (one level)
//! keeps exactly the states and poses it kept before reserves.
//!
//! Pages are dealt to [`PARTITIONS`] parts, so that arrivals at different
//! states can be applied on different threads. A fixed count (not one per
//! thread) keeps the search's answers, truncation included, independent
//! of the number of threads.

use std::mem::size_of;

use rayon::prelude::*;

use crate::graph::Endurance;

/// A discretized search state: graph node, lattice cell, heading bin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(super) struct Key {
    pub node: u32,
    pub lx: i32,
    pub ly: i32,
    pub bin: u32,
}

/// Arrivals ahead of the one being offered whose words are asked for
/// (see [`prefetch`]); their pages' table entries are asked for twice as
/// far ahead.
const AHEAD: usize = 8;

/// Parts of the index, each applied by one thread at a time.
pub(super) const PARTITIONS: usize = 16;

/// Pages are at least 2³ lattice cells a side...
const MIN_PAGE_SHIFT: u32 = 3;
/// ...and larger where the page tables would pass this many entries (16
/// MiB): only lattices far finer than their maps need that.
const MAX_TABLE: usize = 1 << 22;

/// An arrival at a state: its exact root pose and node, the agent's
/// reserve, and where the state's bits are.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Entry {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub node: u32,
    /// Meters of reserve left (0 for an agent that does not tire).
    pub reserve: f32,
    /// While gathered, the state's bit within its page; once queued, its
    /// seen bit's place in its part's bits (closed is one bitmap on).
    pub bit: u64,
}

impl Entry {
    /// Whether this arrival is kept over `other`, of the same state and
    /// cost: the most reserve, then the least root pose, whichever came
    /// first.
    #[inline]
    fn precedes(&self, other: &Self) -> bool {
        (other.reserve.total_cmp(&self.reserve))
            .then(self.x.total_cmp(&other.x))
            .then(self.y.total_cmp(&other.y))
            .then(self.heading.total_cmp(&other.heading))
            .is_lt()
    }
}

/// An arrival offered to the index: an entry, its cost in frames and its
/// page.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Arrival {
    pub entry: Entry,
    pub cost: u32,
    pub page: u32,
}

/// How states map to pages: the reachable lattice cut into squares of
/// `2^shift` cells a side, for each node.
#[derive(Debug, Clone, Copy)]
pub(super) struct Layout {
    shift: u32,
    origin: [i64; 2],
    pages: [usize; 2],
    nodes: usize,
    bins: u32,
    /// Words of one page's bitmap (seen or closed).
    words: usize,
    /// How the agent tires: its states' reserve levels are then kept.
    tiring: Option<Endurance>,
}

/// What a state closed with `reserve` keeps, for an agent that tires as
/// `tiring` says: its reserve's level, plus one (0 is a state never
/// expanded); always 1 for an agent that never tires. Every search over
/// the states closes them so.
#[inline]
pub(super) fn closing(tiring: Option<&Endurance>, reserve: f32) -> u8 {
    tiring.map_or(1, |e| e.level(reserve) + 1)
}

/// Pages are at most 2¹¹ cells a side, so a state's bit in its page fits
/// 32 bits.
const MAX_PAGE_SHIFT: u32 = 11;

impl Layout {
    /// Pages over lattice cells `lx[0]..=lx[1]` × `ly[0]..=ly[1]`, or
    /// `None` if even the largest pages would need tables past
    /// [`MAX_TABLE`] entries (a lattice far finer than any map needs).
    pub(super) fn new(nodes: usize, bins: u32, lx: [i64; 2], ly: [i64; 2]) -> Option<Self> {
        let width = |r: [i64; 2]| r[1].saturating_sub(r[0]).saturating_add(1).max(1) as u64;
        let (wx, wy) = (width(lx), width(ly));
        let pages = |shift: u32| [wx.div_ceil(1 << shift), wy.div_ceil(1 << shift)];
        let fits = |shift: u32| {
            let [px, py] = pages(shift);
            (nodes as u64).saturating_mul(px).saturating_mul(py) <= MAX_TABLE.max(nodes) as u64
        };
        let shift = (MIN_PAGE_SHIFT..=MAX_PAGE_SHIFT).find(|&s| fits(s))?;
        let [px, py] = pages(shift);
        Some(Self {
            shift,
            origin: [lx[0], ly[0]],
            pages: [px as usize, py as usize],
            nodes,
            bins,
            words: (1usize << (2 * shift)) * bins as usize / 64,
            tiring: None,
        })
    }

    /// This layout for an agent that tires as `endurance` says.
    pub(super) fn tiring(self, endurance: Option<Endurance>) -> Self {
        Self { tiring: endurance, ..self }
    }

    #[inline]
    fn closing(&self, reserve: f32) -> u8 {
        closing(self.tiring.as_ref(), reserve)
    }

    /// States of one page.
    pub(super) fn page_states(&self) -> usize {
        self.words * 64
    }

    /// Where the level of a queued entry's state is: its page's bytes
    /// follow the pages before it, as its bits do (two bitmaps a page).
    #[inline]
    fn level_at(&self, bit: u64) -> usize {
        let page_bits = 2 * self.page_states() as u64;
        ((bit / page_bits) as usize) * self.page_states() + (bit % page_bits) as usize
    }

    /// Pages over the reachable lattice, of every node.
    pub(super) fn table_len(&self) -> usize {
        self.nodes * self.pages[0] * self.pages[1]
    }

    /// The page of a key and the key's bit in it, or `None` off the
    /// reachable lattice.
    #[inline]
    pub(super) fn place(&self, key: &Key) -> Option<(u32, u64)> {
        let x = i64::from(key.lx) - self.origin[0];
        let y = i64::from(key.ly) - self.origin[1];
        if x < 0 || y < 0 {
            return None;
        }
        let (px, py) = ((x >> self.shift) as usize, (y >> self.shift) as usize);
        let node = key.node as usize;
        if px >= self.pages[0] || py >= self.pages[1] || node >= self.nodes {
            return None;
        }
        let page = (node * self.pages[1] + py) * self.pages[0] + px;
        let mask = (1i64 << self.shift) - 1;
        let cell = ((y & mask) << self.shift | (x & mask)) as u64;
        // Fits: there are at most MAX_TABLE pages, or one per node.
        Some((page as u32, cell * u64::from(self.bins) + u64::from(key.bin)))
    }
}

/// Bytes the estimate charges per queued entry: three entries' worth, its
/// own, the spare room of a bucket that grew by doubling, and its share
/// of the level's arrivals gathered before they are queued, so that what
/// the search holds stays within its budget.
const ENTRY_BYTES: usize = 3 * size_of::<Entry>();

/// The index: the page layout and its parts.
pub(super) struct Index {
    layout: Layout,
    parts: Vec<Partition>,
}

impl Index {
    /// An empty index; each part may hold its share of `budget` bytes.
    pub(super) fn new(layout: Layout, longest_edge: u32, budget: usize) -> Self {
        let table = layout.table_len().div_ceil(PARTITIONS);
        let share = budget.saturating_sub(table * PARTITIONS * size_of::<u32>()) / PARTITIONS;
        let parts = (0..PARTITIONS).map(|_| Partition::new(table, longest_edge, share)).collect();
        Self { layout, parts }
    }

    /// Applies arrivals gathered by tasks over consecutive states (each
    /// task's lists by part: every part takes its own in task order, so
    /// that which new states a full budget drops does not depend on the
    /// split), then takes the states to expand at `next` (see
    /// [`level`](Self::level)).
    pub(super) fn settle(&mut self, gathered: &[Vec<Vec<Arrival>>], next: u32, parallel: bool) {
        let layout = &self.layout;
        let settle = |(p, part): (usize, &mut Partition)| {
            for task in gathered {
                let list = &task[p];
                for (i, a) in list.iter().enumerate() {
                    if let Some(ahead) = list.get(i + 2 * AHEAD) {
                        prefetch(&part.table, ahead.page as usize / PARTITIONS);
                    }
                    if let Some(ahead) = list.get(i + AHEAD) {
                        part.prefetch(layout, ahead);
                    }
                    part.offer(layout, a);
                }
            }
            part.take_level(layout, next);
        };
        if parallel {
            self.parts.par_iter_mut().enumerate().for_each(settle);
        } else {
            self.parts.iter_mut().enumerate().for_each(settle);
        }
    }

    /// The states taken by the last [`settle`](Self::settle), part by
    /// part, each part's by state, in slices of at most `chunk` states
    /// (none empty).
    pub(super) fn level(&self, chunk: usize) -> impl Iterator<Item = &[Entry]> {
        self.parts.iter().flat_map(move |p| p.taken.chunks(chunk.max(1)))
    }

    /// States in [`level`](Self::level).
    pub(super) fn level_len(&self) -> usize {
        self.parts.iter().map(|p| p.taken.len()).sum()
    }

    /// Whether the state at `bit` of page `page` (as [`Layout::place`]
    /// gives them) has been expanded: an arrival there is then dropped
    /// anyway, so the search need not gather it.
    #[cfg(test)]
    #[inline]
    pub(super) fn closed(&self, page: u32, bit: u64, reserve: f32) -> bool {
        self.closed_word(page, bit).is_some_and(|at| self.is_closed(at, bit, reserve))
    }

    /// Asks for page `page`'s entry in its part's table ahead of
    /// [`closed_word`](Self::closed_word).
    #[inline]
    pub(super) fn prefetch_table(&self, page: u32) {
        let part = &self.parts[page as usize % PARTITIONS];
        prefetch(&part.table, page as usize / PARTITIONS);
    }

    /// Where the closed bit of the state at `bit` of page `page` is (its
    /// part and word), or `None` while its page has no bits (the state is
    /// then open), with the word asked of the memory system ahead: the
    /// search looks a state up here, and reads its bit
    /// ([`is_closed`](Self::is_closed)) some arrivals later, so that the
    /// cache misses of many overlap instead of stalling it one by one.
    ///
    /// For an agent that tires, the place is of the state's level byte.
    #[inline]
    pub(super) fn closed_word(&self, page: u32, bit: u64) -> Option<(usize, usize)> {
        let p = page as usize % PARTITIONS;
        let part = &self.parts[p];
        match part.table[page as usize / PARTITIONS] {
            0 => None,
            n => {
                let page = n as usize - 1;
                if self.layout.tiring.is_some() {
                    let at = page * self.layout.page_states() + bit as usize;
                    prefetch(&part.levels, at);
                    return Some((p, at));
                }
                let words = self.layout.words;
                let word = page * 2 * words + words + (bit / 64) as usize;
                prefetch(&part.bits, word);
                Some((p, word))
            }
        }
    }

    /// Whether the state at `bit` of a page, whose closed word
    /// [`closed_word`](Self::closed_word) found at `at`, has been
    /// expanded (for an agent that tires: with at least the level of
    /// `reserve`).
    #[inline]
    pub(super) fn is_closed(&self, at: (usize, usize), bit: u64, reserve: f32) -> bool {
        let part = &self.parts[at.0];
        if self.layout.tiring.is_some() {
            return part.levels[at.1] >= self.layout.closing(reserve);
        }
        part.bits[at.1] & (1 << (bit % 64)) != 0
    }

    /// Entries still queued, those of closed states included.
    pub(super) fn queued(&self) -> usize {
        self.parts.iter().map(|p| p.queued).sum()
    }

    /// Distinct states seen.
    pub(super) fn states(&self) -> usize {
        self.parts.iter().map(|p| p.states).sum()
    }

    /// Whether a new state was dropped for want of memory.
    pub(super) fn truncated(&self) -> bool {
        self.parts.iter().any(|p| p.truncated)
    }

    /// Bytes held now, by the containers' capacities.
    pub(super) fn memory_bytes(&self) -> usize {
        self.parts.iter().map(Partition::memory_bytes).sum()
    }
}

/// One part of the index: the pages dealt to it (page `p` to part
/// `p % PARTITIONS`) and the queue of their states.
struct Partition {
    /// Page `p`'s entry at `p / PARTITIONS`: 1 + its number here, or 0
    /// while it has none.
    table: Vec<u32>,
    /// Each page's words: a bitmap of the states seen, then one of those
    /// closed (expanded).
    bits: Vec<u64>,
    /// For an agent that tires, each page's states' levels as closed
    /// ([`closing`]; 0 while open), a byte a state; else empty.
    levels: Vec<u8>,
    /// Dial's bucket queue on a ring: costs are whole frames and every
    /// arrival lies at most one edge's frames past the level being
    /// expanded, so `longest edge + 1` buckets suffice.
    ring: Vec<Vec<Entry>>,
    /// The level last taken, by state.
    taken: Vec<Entry>,
    /// Room to take a level in: its entries' sort keys, and the entries
    /// chosen.
    keys: Vec<u64>,
    chosen: Vec<Entry>,
    queued: usize,
    /// Most bytes this part may hold, by the estimate.
    budget: usize,
    states: usize,
    truncated: bool,
}

impl Partition {
    fn new(table: usize, longest_edge: u32, budget: usize) -> Self {
        Self {
            table: vec![0; table],
            bits: Vec::new(),
            levels: Vec::new(),
            ring: vec![Vec::new(); longest_edge as usize + 1],
            taken: Vec::new(),
            keys: Vec::new(),
            chosen: Vec::new(),
            queued: 0,
            budget,
            states: 0,
            truncated: false,
        }
    }

    /// The estimate the budget is held to.
    fn estimate(&self) -> usize {
        self.bits.len() * 8 + self.levels.len() + self.queued * ENTRY_BYTES
    }

    /// Asks ahead for the words [`offer`](Self::offer) will read for `a`
    /// (if its page has bits yet).
    #[inline]
    fn prefetch(&self, layout: &Layout, a: &Arrival) {
        if let n @ 1.. = self.table[a.page as usize / PARTITIONS] {
            let word = (n as usize - 1) * 2 * layout.words + (a.entry.bit / 64) as usize;
            prefetch(&self.bits, word);
            prefetch(&self.bits, word + layout.words);
            if layout.tiring.is_some() {
                let at = (n as usize - 1) * layout.page_states() + a.entry.bit as usize;
                prefetch(&self.levels, at);
            }
        }
    }

    /// Queues an arrival at its cost, unless its state is closed (or new
    /// and past the budget).
    fn offer(&mut self, layout: &Layout, a: &Arrival) {
        let page_words = 2 * layout.words;
        let page_levels = if layout.tiring.is_some() { layout.page_states() } else { 0 };
        let slot = a.page as usize / PARTITIONS;
        let at = match self.table[slot] {
            0 => {
                if self.estimate() + page_words * 8 + page_levels + ENTRY_BYTES > self.budget {
                    self.truncated = true;
                    return;
                }
                let at = self.bits.len();
                let Ok(n) = u32::try_from(at / page_words + 1) else {
                    self.truncated = true;
                    return;
                };
                self.bits.resize(at + page_words, 0);
                self.levels.resize(self.levels.len() + page_levels, 0);
                self.table[slot] = n;
                at
            }
            n => (n as usize - 1) * page_words,
        };
        let bit = at as u64 * 64 + a.entry.bit;
        let (word, mask) = ((bit / 64) as usize, 1 << (bit % 64));
        if self.bits[word] & mask == 0 {
            if self.estimate() + ENTRY_BYTES > self.budget {
                self.truncated = true;
                return;
            }
            self.bits[word] |= mask;
            self.states += 1;
        } else if self.closed(layout, bit, a.entry.reserve) {
            return;
        }
        let n = self.ring.len();
        self.ring[a.cost as usize % n].push(Entry { bit, ..a.entry });
        self.queued += 1;
    }

    /// Takes the states to expand at `cost`, ordered by state, each
    /// closed as it is taken: of its entries there, the one with the least
    /// pose is kept; later entries of a closed state (costlier ones) are
    /// dropped.
    fn take_level(&mut self, layout: &Layout, cost: u32) {
        let n = self.ring.len();
        // The bucket becomes the level; the last level's vector, emptied,
        // takes its place with about the room the next level there needs
        // (sizes change slowly), so no bucket keeps the largest's room.
        self.taken.clear();
        let slot = &mut self.ring[cost as usize % n];
        std::mem::swap(&mut self.taken, slot);
        slot.shrink_to(self.taken.len());
        self.queued -= self.taken.len();
        if self.take_by_keys(layout) {
            return;
        }
        self.taken.sort_unstable_by_key(|e| e.bit);
        // Each state's entries are now together: keep the first of each
        // that an open state takes, in the place of its first.
        let mut taken = std::mem::take(&mut self.taken);
        let mut kept = 0;
        let mut held: Option<Entry> = None;
        for i in 0..taken.len() {
            let e = taken[i];
            match &mut held {
                Some(h) if h.bit == e.bit => {
                    if e.precedes(h) {
                        *h = e;
                    }
                }
                _ => {
                    if let Some(h) = held.replace(e).filter(|h| self.close(layout, h)) {
                        taken[kept] = h;
                        kept += 1;
                    }
                }
            }
        }
        if let Some(h) = held.filter(|h| self.close(layout, h)) {
            taken[kept] = h;
            kept += 1;
        }
        taken.truncate(kept);
        self.taken = taken;
    }

    /// Whether the state at queued bit `bit` is closed to an arrival with
    /// `reserve` (see [`closing`]).
    #[inline]
    fn closed(&self, layout: &Layout, bit: u64, reserve: f32) -> bool {
        if layout.tiring.is_some() {
            return self.levels[layout.level_at(bit)] >= layout.closing(reserve);
        }
        self.bits[(bit / 64) as usize + layout.words] & (1 << (bit % 64)) != 0
    }

    /// Closes the state of `e`, its chosen entry at the level taken, and
    /// says whether it is to be expanded: unless closed before (for an
    /// agent that tires, at its reserve's level or higher).
    #[inline]
    fn close(&mut self, layout: &Layout, e: &Entry) -> bool {
        if self.closed(layout, e.bit, e.reserve) {
            return false;
        }
        if layout.tiring.is_some() {
            self.levels[layout.level_at(e.bit)] = layout.closing(e.reserve);
        } else {
            self.bits[(e.bit / 64) as usize + layout.words] |= 1 << (e.bit % 64);
        }
        true
    }

    /// [`take_level`](Self::take_level)'s sort and choice, by sorting
    /// one word per entry (its state's bit above its place in the level)
    /// rather than the entries, when the two fit a word; false (nothing
    /// done) when they do not.
    fn take_by_keys(&mut self, layout: &Layout) -> bool {
        let n = self.taken.len() as u64;
        let place_bits = u64::BITS - n.leading_zeros();
        // Every state bit is below the bits' count.
        let state_bits = u64::BITS - (self.bits.len() as u64 * 64).leading_zeros();
        if place_bits + state_bits > u64::BITS {
            return false;
        }
        let (mut keys, mut chosen) =
            (std::mem::take(&mut self.keys), std::mem::take(&mut self.chosen));
        keys.clear();
        keys.extend(self.taken.iter().enumerate().map(|(i, e)| e.bit << place_bits | i as u64));
        keys.sort_unstable();
        chosen.clear();
        let mut held: Option<Entry> = None;
        for &k in &keys {
            let e = self.taken[(k & ((1 << place_bits) - 1)) as usize];
            match &mut held {
                Some(h) if h.bit == e.bit => {
                    if e.precedes(h) {
                        *h = e;
                    }
                }
                // A state's entries are together: the last state's choice
                // is made, and goes unless closed before.
                _ => chosen.extend(held.replace(e).filter(|h| self.close(layout, h))),
            }
        }
        chosen.extend(held.filter(|h| self.close(layout, h)));
        self.keys = keys;
        self.chosen = std::mem::replace(&mut self.taken, chosen);
        true
    }

    fn memory_bytes(&self) -> usize {
        self.keys.capacity() * size_of::<u64>()
            + self.chosen.capacity() * size_of::<Entry>()
            + self.table.capacity() * size_of::<u32>()
            + self.bits.capacity() * 8
            + self.levels.capacity()
            + (self.ring.iter().chain([&self.taken]))
                .map(|b| b.capacity() * size_of::<Entry>())
                .sum::<usize>()
    }
}

/// Asks for the cache line of `words[at]` ahead of its read (a hint: no
/// effect on any value, and none at all off x86-64).
#[inline(always)]
pub(super) fn prefetch<T>(words: &[T], at: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(word) = words.get(at) {
        // SAFETY: prefetching reads nothing the program sees, and the
        // address is of a live element.
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                std::ptr::from_ref(word).cast::<i8>(),
            );
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (words, at);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn index(budget: usize) -> (Layout, Index) {
        let layout = Layout::new(200, 32, [-20, 20], [-20, 20]).expect("fits");
        (layout, Index::new(layout, 10, budget))
    }

    /// Offers one arrival, its pose `x` = `id`, then takes level `next`;
    /// the ids of the level's states.
    fn offer(
        layout: &Layout,
        index: &mut Index,
        key: Key,
        cost: u32,
        id: u32,
        next: u32,
    ) -> Vec<u32> {
        let mut lists = vec![Vec::new(); PARTITIONS];
        if let Some((page, bit)) = layout.place(&key) {
            let entry = Entry { x: f64::from(id), node: key.node, bit, ..Entry::default() };
            lists[page as usize % PARTITIONS].push(Arrival { entry, cost, page });
        }
        index.settle(&[lists], next, false);
        index.level(usize::MAX).flatten().map(|e| e.x as u32).collect()
    }

    #[test]
    fn a_state_is_taken_once_at_its_cheapest_least_pose_arrival_then_closed() {
        let (layout, mut index) = index(usize::MAX);
        let key = Key { node: 3, lx: -9, ly: 17, bin: 31 };
        offer(&layout, &mut index, key, 5, 7, 0);
        offer(&layout, &mut index, key, 4, 8, 0); // cheaper
        offer(&layout, &mut index, key, 4, 2, 0); // a tie, later, with a lesser pose
        offer(&layout, &mut index, Key { ly: 16, ..key }, 4, 3, 0); // another state
        let mut level = offer(&layout, &mut index, Key { node: 150, ..key }, 4, 4, 4);
        assert_eq!(index.states(), 3);
        level.sort_unstable();
        assert_eq!(level, [2, 3, 4]);
        // Closed: its entry at 5 is dropped, and a later arrival is not
        // queued.
        assert!(offer(&layout, &mut index, key, 6, 5, 5).is_empty());
        assert_eq!(index.queued(), 0);
        let (page, bit) = layout.place(&key).expect("on the lattice");
        assert!(index.closed(page, bit, 0.0));
        // Off the lattice: nowhere to go.
        assert!(layout.place(&Key { lx: 100, ..key }).is_none());
        assert!(layout.place(&Key { node: 200, ..key }).is_none());
    }

    #[test]
    fn past_its_budget_the_index_drops_new_states_and_says_so() {
        let (layout, mut index) = index(PARTITIONS * 3000 + 200 * 36 * 4);
        for node in 0..100 {
            offer(&layout, &mut index, Key { node, lx: 0, ly: 0, bin: 0 }, 1, node, 0);
        }
        assert!(index.truncated());
        assert!(index.states() < 100 && index.states() > 0);
    }

    #[test]
    fn fine_lattices_take_larger_pages_not_larger_tables() {
        let layout = Layout::new(4, 1024, [-1 << 18, 1 << 18], [-1 << 18, 1 << 18]);
        let layout = layout.expect("fits with large pages");
        assert!(layout.table_len() <= MAX_TABLE);
        assert!(layout.shift > MIN_PAGE_SHIFT);
        let key = Key { node: 3, lx: (1 << 18) - 1, ly: -1 << 18, bin: 1023 };
        let (page, bit) = layout.place(&key).expect("on the lattice");
        assert!((page as usize) < layout.table_len());
        assert!(bit < layout.words as u64 * 64);
        assert!(Layout::new(1 << 20, 32, [0, 1 << 30], [0, 1 << 30]).is_none());
    }
}
