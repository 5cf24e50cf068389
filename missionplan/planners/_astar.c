/* A* on a 26-connected voxel grid given as a 2.5-D column map, optimal on the grid.
 *
 * search(lo, hi, shape, ground, start, goal, heuristic, progress, progress_every[, dense_limit], *, top=None,
 *        weight=1.0, max_expanded=0, fallback=())
 *   lo, hi      : C-contiguous uint16 buffers of nx*ny, index ix*ny + iy. Column (ix, iy) is blocked
 *                 from lo to hi inclusive; lo > hi (lo = 65535, hi = 0) means no blocked interval.
 *   shape       : (nx, ny, nz). Cells with iz < ground are blocked too, and so is outside the grid.
 *   top         : None, or a uint16 buffer like lo: the column's ceiling, cells iz > top are blocked
 *                 (terrain maps). It only enters where blocked bits are made (dense_init, page_of),
 *                 never the search loop, so a flat map's search runs exactly as before.
 *   heuristic   : 0 = Euclidean (the paper's), 1 = octile (the exact obstacle-free 26-grid
 *                 distance: admissible, consistent and never below Euclidean, so fewer expansions)
 *   progress    : None or a callable taking the number of expanded nodes, called every
 *                 progress_every expansions; Ctrl-C is honoured at the same points.
 *   dense_limit : grids of at most this many cells (default DEFAULT_DENSE_LIMIT) keep per-cell
 *                 state in dense arrays, 10 bytes a cell; larger grids keep it in pages of
 *                 8 x 8 x 8 cells made as the search reaches them, found through a hash table
 *                 (below), so memory follows the search, not the box.
 *   weight      : the heuristic times this (weighted A*): 1 is optimal; above 1 the path costs at
 *                 most weight times the optimum (no node is reopened) and far fewer nodes are expanded
 *                 where obstacles make the heuristic weak. Popped f may then decrease: such a search
 *                 keeps an open list made for it (open_init), so none is lost.
 *   max_expanded: stop after this many expansions (0: no limit)
 *   fallback    : weights to go on with, in turn, each time max_expanded more expansions run out:
 *                 the search continues from where it stands (its closed nodes and open list, every
 *                 open node keyed again with the new weight) rather than starting again, so no
 *                 expansion is wasted. Still within the new weight of the optimum: a node closed
 *                 under a smaller weight has g within that weight of its optimum, which is all
 *                 weighted A*'s bound asks of closed nodes. The last weight has no budget.
 * Returns (cells, cost, expanded, weight): cells a flat list [x0, y0, z0, x1, ...] from start to
 * goal (None when the goal is unreachable: cost inf; or the budget ran out: cost nan), cost in
 * cell units, weight the one the search ended with.
 *
 * Why it is fast: in dense mode a one-cell blocked border removes bounds checks from the
 * inner loop and the blocked bit lives beside the state bits; neighbour offsets and step
 * costs are precomputed; per-cell state is one byte plus a parent direction byte and a
 * double g; the open list is a bucketed heap (below) with lazy deletion, the duplicates left
 * behind dropped before a bucket is sorted, and ties on f (f rounded to KEY_QUANTUM, below) go
 * to the larger g (the node nearer the goal), which keeps the search from widening across
 * plateaus of equal f: on an open grid it expands only the path. Paged mode runs the same loop (run() below, specialised twice by the
 * compiler); only a node on its brick's surface takes the slower way to its neighbours.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define BLOCKED 1
#define CLOSED 2
#define SEEN 4 /* g and parent are set; an unseen cell's g is infinite (g is never cleared) */
#define KEYED 8 /* while the open list is keyed again: this node has its new entry */
#define NO_PARENT 255
#define DEFAULT_DENSE_LIMIT ((Py_ssize_t)1 << 25) /* 33.5 M cells: about 0.34 GB of dense state */

typedef struct {
    double f;
    float h;
    uint32_t node; /* see State: a cell index in the padded grid (dense) or page * PAGE + index in brick */
} Entry;

typedef struct {
    Entry *items;
    size_t size, capacity;
} Vec;

static int vec_push(Vec *v, Entry e) {
    if (v->size == v->capacity) {
        size_t cap = v->capacity ? v->capacity * 2 : 64;
        Entry *items = realloc(v->items, cap * sizeof(Entry));
        if (!items) return -1;
        v->items = items;
        v->capacity = cap;
    }
    v->items[v->size++] = e;
    return 0;
}

static inline int before(const Entry *a, const Entry *b) { return a->f < b->f || (a->f == b->f && a->h < b->h); }

/* Binary heap over a Vec, for the entries of the current bucket only. */
static void sift_up(Entry *items, size_t i) {
    Entry e = items[i];
    while (i > 0) {
        size_t parent = (i - 1) / 2;
        if (!before(&e, &items[parent])) break;
        items[i] = items[parent];
        i = parent;
    }
    items[i] = e;
}

static void sift_down(Entry *items, size_t n, size_t i) {
    Entry e = items[i];
    for (;;) {
        size_t child = 2 * i + 1;
        if (child >= n) break;
        if (child + 1 < n && before(&items[child + 1], &items[child])) child++;
        if (!before(&items[child], &e)) break;
        items[i] = items[child];
        i = child;
    }
    items[i] = e;
}

/* The open list. With a consistent heuristic the popped f never decreases, so entries are
 * kept in buckets of f (width BUCKET_WIDTH cells, counted from the start's f) and only
 * entries of the lowest non-empty bucket are ordered: when a bucket becomes current its
 * entries are gathered into one run and sorted (sequential, cache-friendly), and entries
 * pushed into it meanwhile go to a small heap beside it; a pop takes the smaller of the two
 * heads. Order stays exact, ties included, and entries beyond the final cost are only ever
 * appended. A bucket is a list of chunks (the first small, later ones larger: most buckets
 * hold few entries, a few hold thousands), and the chunks of a bucket gathered go back to
 * spare lists for the buckets ahead: growing each bucket as one array copied it at every
 * doubling into memory fresh from the system, which cost as much as the search's own work
 * on long routes. */
#define BUCKET_WIDTH 0.002
#define CHUNK_CLASSES 3
static const uint32_t CHUNK_ENTRIES[CHUNK_CLASSES] = {15, 63, 255}; /* 256 B, 1 KB, 4 KB a chunk */
typedef struct Chunk {
    struct Chunk *next;
    uint32_t used, size_class;
    Entry items[]; /* CHUNK_ENTRIES[size_class] */
} Chunk;

typedef struct {
    Chunk **buckets; /* each bucket's chunks, the one being filled first */
    size_t count, current;
    int started; /* the current bucket's entries are in run (and the bucket is empty) */
    Vec run;     /* the current bucket, sorted */
    size_t next; /* entries of run not yet popped start here */
    Vec late;    /* heap of entries pushed into the current bucket after it was gathered */
    Chunk *spare[CHUNK_CLASSES];
    double f0;
    double per_bucket; /* 1 / the bucket width */
    int exact; /* 1: the sorted runs above; 0 (weighted A*): see open_init */
} Open;

/* An empty open list for a search with this weight, whose start is h_start (the heuristic,
 * unweighted) from the goal, and whose first key is f0. Weighted A*'s popped keys decrease
 * whenever it steps toward the goal (by up to (weight - 1) sqrt 3 a step), so the sorted-run
 * scheme would file nearly every entry in its heap; instead the buckets count from h_start
 * (no key of a consistent search is lower: g + weight h >= g + h >= h_start), the current
 * bucket moves back when an entry lands below it, and a pop takes the least entry of the
 * current bucket by a scan. Still exact. */
static void open_init(Open *o, double weight, double h_start, double f0) {
    memset(o, 0, sizeof *o);
    o->exact = weight == 1.0;
    o->f0 = o->exact ? f0 : h_start;
    /* bounded bucket counts on huge maps: about 2^20 between the lowest and the start's key */
    const double width = o->exact ? BUCKET_WIDTH : fmax(BUCKET_WIDTH, (weight - 1.0) * h_start / 1048576.0);
    o->per_bucket = 1.0 / width;
}

/* Quicksort (median of three, insertion sort below 16) with the comparison inlined:
 * qsort's callback per comparison cost more than the search itself. */
static void sort_entries(Entry *a, size_t n) {
    while (n > 16) {
        size_t mid = n / 2, last = n - 1;
        if (before(&a[mid], &a[0])) { Entry t = a[mid]; a[mid] = a[0]; a[0] = t; }
        if (before(&a[last], &a[0])) { Entry t = a[last]; a[last] = a[0]; a[0] = t; }
        if (before(&a[last], &a[mid])) { Entry t = a[last]; a[last] = a[mid]; a[mid] = t; }
        Entry pivot = a[mid];
        size_t i = 0, j = last;
        for (;;) {
            while (before(&a[i], &pivot)) i++;
            while (before(&pivot, &a[j])) j--;
            if (i >= j) break;
            Entry t = a[i]; a[i] = a[j]; a[j] = t;
            i++, j--;
        }
        /* recurse into the smaller part, loop on the larger */
        if (j + 1 < n - j - 1) {
            sort_entries(a, j + 1);
            a += j + 1, n -= j + 1;
        } else {
            sort_entries(a + j + 1, n - j - 1);
            n = j + 1;
        }
    }
    for (size_t i = 1; i < n; i++) {
        Entry e = a[i];
        size_t j = i;
        while (j > 0 && before(&e, &a[j - 1])) { a[j] = a[j - 1]; j--; }
        a[j] = e;
    }
}

static int open_push(Open *o, Entry e) {
    const double k = (e.f - o->f0) * o->per_bucket; /* monotone in f, as the order needs; no division */
    size_t b;
    if (!o->exact) {
        b = k <= 0.0 ? 0 : (size_t)k;
        if (b < o->current) o->current = b;
    } else if ((b = k <= (double)o->current ? o->current : (size_t)k) == o->current && o->started) {
        if (vec_push(&o->late, e) < 0) return -1;
        sift_up(o->late.items, o->late.size - 1);
        return 0;
    }
    if (b >= o->count) {
        size_t count = o->count ? o->count : 1024;
        while (count <= b) count *= 2;
        Chunk **buckets = realloc(o->buckets, count * sizeof(Chunk *));
        if (!buckets) return -1;
        memset(buckets + o->count, 0, (count - o->count) * sizeof(Chunk *));
        o->buckets = buckets;
        o->count = count;
    }
    Chunk *c = o->buckets[b];
    if (!c || c->used == CHUNK_ENTRIES[c->size_class]) {
        const uint32_t k = !c ? 0 : c->size_class + 1 < CHUNK_CLASSES ? c->size_class + 1 : CHUNK_CLASSES - 1;
        Chunk *fresh = o->spare[k];
        if (fresh) o->spare[k] = fresh->next;
        else if (!(fresh = malloc(sizeof(Chunk) + CHUNK_ENTRIES[k] * sizeof(Entry)))) return -1;
        fresh->next = c, fresh->used = 0, fresh->size_class = k;
        o->buckets[b] = c = fresh;
    }
    c->items[c->used++] = e;
    return 0;
}

static inline void spare(Open *o, Chunk *c) {
    c->next = o->spare[c->size_class];
    o->spare[c->size_class] = c;
}

/* Bucket b into the run, sorted; entries for nodes already closed (flags: the search's, see
 * State) are dropped first: most entries are such duplicates, left behind when a node's g
 * improved, and sorting them cost more than the search's own work. Returns -1 when out of memory. */
static int open_gather(Open *o, size_t b, const uint8_t *flags) {
    size_t n = 0;
    for (const Chunk *c = o->buckets[b]; c; c = c->next) n += c->used;
    if (n > o->run.capacity) {
        size_t cap = o->run.capacity ? o->run.capacity : 1024;
        while (cap < n) cap *= 2;
        free(o->run.items); /* nothing in it is still wanted */
        if (!(o->run.items = malloc(cap * sizeof(Entry)))) {
            o->run.capacity = 0;
            return -1;
        }
        o->run.capacity = cap;
    }
    Entry *out = o->run.items;
    size_t kept = 0;
    for (Chunk *c = o->buckets[b], *next; c; c = next) {
        next = c->next;
        for (size_t i = 0; i < c->used; i++)
            if (!(flags[c->items[i].node] & CLOSED)) out[kept++] = c->items[i];
        spare(o, c);
    }
    o->buckets[b] = NULL;
    o->run.size = kept;
    o->next = 0;
    sort_entries(out, kept);
    return 0;
}

/* Weighted A*'s pop (open_init): the least entry of the lowest non-empty bucket, its place
 * filled with the bucket's last entry; entries for closed nodes are dropped on the way. */
static int open_pop_scan(Open *o, Entry *e, const uint8_t *flags) {
    for (;;) {
        while (o->current < o->count && !o->buckets[o->current]) o->current++;
        if (o->current >= o->count) return 0;
        Entry *best = NULL;
        for (Chunk **link = &o->buckets[o->current]; *link;) {
            Chunk *const c = *link;
            size_t kept = 0;
            for (size_t i = 0; i < c->used; i++) {
                if (flags[c->items[i].node] & CLOSED) continue;
                c->items[kept] = c->items[i];
                if (!best || before(&c->items[kept], best)) best = &c->items[kept];
                kept++;
            }
            if ((c->used = kept)) {
                link = &c->next;
            } else {
                *link = c->next;
                spare(o, c);
            }
        }
        if (!best) continue; /* nothing open left in this bucket */
        Chunk *const head = o->buckets[o->current];
        *e = *best;
        *best = head->items[--head->used];
        if (!head->used) {
            o->buckets[o->current] = head->next;
            spare(o, head);
        }
        return 1;
    }
}

/* Pops the smallest entry into *e; returns 0 when the open list is empty, -1 when out of memory. */
static int open_pop(Open *o, Entry *e, const uint8_t *flags) {
    if (!o->exact) return open_pop_scan(o, e, flags);
    for (;;) {
        const int have_run = o->next < o->run.size;
        if (have_run || o->late.size) {
            if (have_run && (!o->late.size || !before(&o->late.items[0], &o->run.items[o->next]))) {
                *e = o->run.items[o->next++];
            } else {
                *e = o->late.items[0];
                o->late.items[0] = o->late.items[--o->late.size];
                if (o->late.size) sift_down(o->late.items, o->late.size, 0);
            }
            return 1;
        }
        o->run.size = o->next = 0;
        if (o->started) o->current++;
        if (o->current >= o->count) return 0;
        o->started = 1;
        if (open_gather(o, o->current, flags) < 0) return -1;
    }
}

/* Calls visit(ctx, items, n) on every span of entries still in the open list; with release, each
 * chunk is freed once visited (the open list is then left for open_free only). */
static int open_visit(Open *o, int (*visit)(void *, const Entry *, size_t), void *ctx, int release) {
    int failed = 0;
    if (o->next < o->run.size) failed |= visit(ctx, o->run.items + o->next, o->run.size - o->next);
    if (o->late.size) failed |= visit(ctx, o->late.items, o->late.size);
    for (size_t b = 0; b < o->count && !failed; b++)
        for (Chunk *c = o->buckets[b], *next; c && !failed; c = next) {
            next = c->next;
            failed |= visit(ctx, c->items, c->used);
            if (release) {
                free(c);
                o->buckets[b] = next;
            }
        }
    return failed;
}

static void open_free(Open *o) {
    for (size_t i = 0; i < o->count; i++)
        for (Chunk *c = o->buckets[i], *next; c; c = next) {
            next = c->next;
            free(c);
        }
    for (int k = 0; k < CHUNK_CLASSES; k++)
        for (Chunk *c = o->spare[k], *next; c; c = next) {
            next = c->next;
            free(c);
        }
    free(o->buckets);
    free(o->run.items);
    free(o->late.items);
}

/* The open list orders nodes by f rounded to a multiple of KEY_QUANTUM cells, then by h. Without
 * the rounding the tie-break on h hardly ever acted: f values equal on the grid (costs are sums
 * of 1, sqrt 2 and sqrt 3) differ in their last bits by the order g was summed in, so plateaus
 * of equal f were expanded in the order of that noise, across their whole width (tiled Boston,
 * 10 km at 1 m: 2.27 M expansions with the rounding, over 4 M and weighted A* without; at 2 m
 * 0.27 M against 2.2 M; an obstacle-free 200 x 120 x 30 box corner to corner: 199 against
 * 40,851). The rounding costs optimality at most one quantum: the goal is popped with a key at
 * most that of every open node on an optimal path, and each key is within half a quantum of its
 * f. 2^-27 (7.5e-9 cells) is well above the summing noise of g (about 1e-12 a step, so two equal
 * costs rarely straddle a rounding boundary) and far below a difference of two distinct grid
 * costs on grids of a few hundred cells (the brute-force tests compare to 1e-12). */
#define KEY_QUANTUM (1.0 / 134217728.0)
static inline double key_of(double f) { /* f >= 0 and far below 2^36: two conversions, no libm call */
    return (double)(int64_t)(f * (1.0 / KEY_QUANTUM) + 0.5) * KEY_QUANTUM;
}

static const double SQRT2 = 1.4142135623730951;
static const double SQRT3 = 1.7320508075688772;

static inline double heuristic(int kind, long dx, long dy, long dz) {
    double a = labs(dx), b = labs(dy), c = labs(dz);
    if (kind == 0) return sqrt(a * a + b * b + c * c);
    double t;
    if (a < b) { t = a; a = b; b = t; }
    if (b < c) { t = b; b = c; c = t; }
    if (a < b) { t = a; a = b; b = t; }
    return SQRT3 * c + SQRT2 * (b - c) + (a - b);
}

/* Per-cell state lives in three arrays indexed by a node number: flags (BLOCKED, CLOSED, SEEN),
 * parent (the direction the best path came from) and g.
 *
 * Dense mode: the node is the cell's index in the grid padded by one blocked cell on every
 * side, and the arrays cover the whole padded grid.
 *
 * Paged mode: the grid is cut into bricks of 8 x 8 x 8 cells, and a brick gets a page of state
 * the first time the search touches it; node = page * PAGE + the cell's index in its brick.
 * An open-addressing table with 64-bit brick keys maps bricks to pages. Pages only ever get
 * added, so node numbers (4 bytes in the open list) survive the arrays' growth; page 0 is an
 * all-blocked wall shared by every brick outside the grid. Blocked bits are filled from lo/hi
 * once per page, so the inner loop is the dense one. Bricks rather than single cells as keys:
 * a cell's 26 neighbours mostly share its brick (no lookup, few cache lines), and a page costs
 * 10 bytes a cell where a table keyed by cell took 50-80 bytes a touched cell and ran 2.5-4x
 * slower (measured on the 8 km city and a 4000 x 4000 x 60 grid). */
#define BRICK_BITS 3
#define BRICK (1 << BRICK_BITS)          /* cells along each side of a brick */
#define PAGE (1 << (3 * BRICK_BITS))     /* cells in a brick */
#define LOCAL(x, y, z) ((((x) << BRICK_BITS | (y)) << BRICK_BITS) | (z))
#define WALL_PAGE 0
#define NO_PAGE UINT32_MAX
#define MAX_PAGES ((size_t)UINT32_MAX / PAGE)
#define MAX_XY ((int64_t)1 << 24) /* brick keys hold 21 bits of brick x and of brick y */

typedef struct {
    uint64_t key;
    uint32_t page; /* NO_PAGE marks a free slot */
} Slot;

typedef struct {
    int32_t x, y, z;
} Brick;

typedef struct {
    uint8_t *flags, *parent;
    double *g;
    Brick *bricks;          /* paged only, like everything below: each page's brick */
    size_t pages, capacity; /* pages in use and allocated */
    Slot *slots;
    int shift;        /* the table has 1 << (64 - shift) slots */
    size_t max_pages; /* grow the table beyond this many pages (load 1/2) */
} State;

static void state_free(State *st) {
    free(st->flags);
    free(st->parent);
    free(st->g);
    free(st->bricks);
    free(st->slots);
}

static inline uint64_t brick_key(int64_t bx, int64_t by, int64_t bz) {
    return (uint64_t)bx << 42 | (uint64_t)by << 21 | (uint64_t)bz;
}

/* The slot holding key, or the empty slot where it belongs (Fibonacci hashing, linear probing). */
static inline size_t probe(const State *st, uint64_t key) {
    const size_t mask = ((size_t)1 << (64 - st->shift)) - 1;
    size_t i = (size_t)((key * 0x9E3779B97F4A7C15ull) >> st->shift);
    while (st->slots[i].page != NO_PAGE && st->slots[i].key != key) i = (i + 1) & mask;
    return i;
}

static int table_resize(State *st, int bits) {
    const size_t n = (size_t)1 << bits;
    Slot *slots = malloc(n * sizeof(Slot));
    if (!slots) return -1;
    memset(slots, 0xFF, n * sizeof(Slot));
    free(st->slots);
    st->slots = slots;
    st->shift = 64 - bits;
    st->max_pages = n / 2;
    for (size_t p = WALL_PAGE + 1; p < st->pages; p++) {
        const Brick b = st->bricks[p];
        const uint64_t key = brick_key(b.x, b.y, b.z);
        st->slots[probe(st, key)] = (Slot){key, (uint32_t)p};
    }
    return 0;
}

/* Room for `more` new pages, so that no array moves while a node's neighbours are relaxed. */
static int reserve(State *st, size_t more) {
    const size_t need = st->pages + more;
    if (need > MAX_PAGES) return -1;
    if (need > st->capacity) {
        size_t cap = st->capacity ? st->capacity : 64;
        while (cap < need) cap *= 2;
        if (cap > MAX_PAGES) cap = MAX_PAGES;
        uint8_t *flags = realloc(st->flags, cap * PAGE);
        if (!flags) return -1;
        st->flags = flags;
        uint8_t *parent = realloc(st->parent, cap * PAGE);
        if (!parent) return -1;
        st->parent = parent;
        double *g = realloc(st->g, cap * PAGE * sizeof(double));
        if (!g) return -1;
        st->g = g;
        Brick *bricks = realloc(st->bricks, cap * sizeof(Brick));
        if (!bricks) return -1;
        st->bricks = bricks;
        st->capacity = cap;
    }
    if (!st->slots || need > st->max_pages) {
        int bits = st->slots ? 64 - st->shift : 12;
        while (((size_t)1 << bits) / 2 < need) bits++;
        if (table_resize(st, bits) < 0) return -1;
    }
    return 0;
}

typedef struct {
    const uint16_t *lo, *hi, *top; /* top: NULL when there is no ceiling */
    int64_t nx, ny, nz, ground;
    int64_t PY, PZ;         /* dense: padded strides */
    int64_t bnx, bny, bnz;  /* paged: bricks along each axis */
    int64_t goal_x, goal_y, goal_z;
    int kind;
    PyObject *progress;
    Py_ssize_t progress_every;
    double weight;             /* the heuristic's weight: 1 is plain (optimal) A* */
    double h_start;            /* the heuristic (unweighted) from the start to the goal */
    long long max_expanded;    /* stop after this many expansions (0: no limit) */
    int64_t offset[26]; /* node offset of neighbour k: in the padded grid, or inside a brick */
    double step[26];
    int dxs[26], dys[26], dzs[26];
    State st;
    Open open;
    long long expanded;
} Search;

static inline int cell_blocked(const Search *s, int64_t x, int64_t y, int64_t z) {
    if (x < 0 || y < 0 || z < s->ground || x >= s->nx || y >= s->ny || z >= s->nz) return 1;
    const int64_t lo = s->lo[x * s->ny + y], hi = s->hi[x * s->ny + y];
    return (lo <= z && z <= hi) || (s->top && z > s->top[x * s->ny + y]);
}

/* The page of brick (bx, by, bz), made on first touch with its blocked bits read from the
 * column map; room must have been reserved. */
static uint32_t page_of(Search *s, int64_t bx, int64_t by, int64_t bz) {
    if (bx < 0 || by < 0 || bz < 0 || bx >= s->bnx || by >= s->bny || bz >= s->bnz) return WALL_PAGE;
    State *st = &s->st;
    const uint64_t key = brick_key(bx, by, bz);
    const size_t i = probe(st, key);
    if (st->slots[i].page != NO_PAGE) return st->slots[i].page;
    const uint32_t page = (uint32_t)st->pages++;
    st->slots[i] = (Slot){key, page};
    st->bricks[page] = (Brick){(int32_t)bx, (int32_t)by, (int32_t)bz};
    uint8_t *flags = st->flags + (size_t)page * PAGE;
    for (int lx = 0; lx < BRICK; lx++)
        for (int ly = 0; ly < BRICK; ly++) {
            uint8_t *col = flags + LOCAL(lx, ly, 0);
            const int64_t x = bx * BRICK + lx, y = by * BRICK + ly;
            for (int lz = 0; lz < BRICK; lz++) col[lz] = cell_blocked(s, x, y, bz * BRICK + lz) ? BLOCKED : 0;
        }
    return page;
}

/* Paged mode: the pages of the bricks around a node's own, cache[(ox * 3 + oy) * 3 + oz] for
 * brick steps ox, oy, oz in 0..2 (1: the same brick), filled where a neighbour lies. */
static inline void neighbour_pages(Search *s, uint32_t node, uint32_t cache[27]) {
    const int l = (int)(node & (PAGE - 1));
    const int lx = l >> (2 * BRICK_BITS), ly = (l >> BRICK_BITS) & (BRICK - 1), lz = l & (BRICK - 1);
    const Brick b = s->st.bricks[node / PAGE];
    for (int ox = lx == 0 ? 0 : 1; ox <= (lx == BRICK - 1 ? 2 : 1); ox++)
        for (int oy = ly == 0 ? 0 : 1; oy <= (ly == BRICK - 1 ? 2 : 1); oy++)
            for (int oz = lz == 0 ? 0 : 1; oz <= (lz == BRICK - 1 ? 2 : 1); oz++) {
                const int c = (ox * 3 + oy) * 3 + oz;
                cache[c] = c == 13 ? node / PAGE : page_of(s, b.x + ox - 1, b.y + oy - 1, b.z + oz - 1);
            }
}

/* Paged mode: the node one step (dx, dy, dz) from a node, given neighbour_pages(). */
static inline uint32_t paged_neighbour(uint32_t node, int dx, int dy, int dz, const uint32_t cache[27]) {
    const int l = (int)(node & (PAGE - 1));
    const int ax = (l >> (2 * BRICK_BITS)) + dx, ay = ((l >> BRICK_BITS) & (BRICK - 1)) + dy, az = (l & (BRICK - 1)) + dz;
    /* -1 -> brick step 0, 0..BRICK-1 -> 1, BRICK -> 2 */
    const int ox = (ax + BRICK) >> BRICK_BITS, oy = (ay + BRICK) >> BRICK_BITS, oz = (az + BRICK) >> BRICK_BITS;
    return cache[(ox * 3 + oy) * 3 + oz] * PAGE + LOCAL(ax & (BRICK - 1), ay & (BRICK - 1), az & (BRICK - 1));
}

static inline void node_cell(const Search *s, uint32_t node, int paged, int64_t *x, int64_t *y, int64_t *z) {
    if (paged) {
        const Brick b = s->st.bricks[node / PAGE];
        const int l = (int)(node & (PAGE - 1));
        *x = (int64_t)b.x * BRICK + (l >> (2 * BRICK_BITS));
        *y = (int64_t)b.y * BRICK + ((l >> BRICK_BITS) & (BRICK - 1));
        *z = (int64_t)b.z * BRICK + (l & (BRICK - 1));
    } else {
        *x = (int64_t)node / (s->PY * s->PZ) - 1;
        *y = ((int64_t)node / s->PZ) % s->PY - 1;
        *z = (int64_t)node % s->PZ - 1;
    }
}

/* The node a path reached `node` from. Neighbour 25 - k lies opposite neighbour k. */
static uint32_t parent_node(Search *s, uint32_t node, int paged) {
    const int k = s->st.parent[node];
    if (!paged) return (uint32_t)((int64_t)node - s->offset[k]);
    int64_t x, y, z;
    node_cell(s, node, paged, &x, &y, &z);
    x -= s->dxs[k], y -= s->dys[k], z -= s->dzs[k];
    const uint32_t page = s->st.slots[probe(&s->st, brick_key(x / BRICK, y / BRICK, z / BRICK))].page;
    return page * PAGE + LOCAL(x % BRICK, y % BRICK, z % BRICK); /* the page exists: the parent was expanded */
}

/* Weighted A* from where the search stands: every open node keyed again with s->weight, from its
 * best g so far; closed nodes and stale duplicates are dropped. The old chunks are freed as they
 * are read, so the open list is not held twice. Returns -1 when out of memory. */
typedef struct {
    Search *s;
    int paged, pass;
    double lowest;
} Rekey;

static int rekey_visit(void *ctx, const Entry *items, size_t n) {
    Rekey *r = ctx;
    Search *s = r->s;
    uint8_t *const flags = s->st.flags;
    for (size_t i = 0; i < n; i++) {
        const uint32_t node = items[i].node;
        if (flags[node] & (CLOSED | KEYED)) continue;
        int64_t x, y, z;
        node_cell(s, node, r->paged, &x, &y, &z);
        const double h = s->weight * heuristic(s->kind, s->goal_x - x, s->goal_y - y, s->goal_z - z);
        const Entry e = {key_of(s->st.g[node] + h), (float)h, node};
        if (r->pass == 0) {
            if (e.f < r->lowest) r->lowest = e.f;
            continue;
        }
        flags[node] |= KEYED;
        if (open_push(&s->open, e) < 0) return 1;
    }
    return 0;
}

static int unkey_visit(void *ctx, const Entry *items, size_t n) {
    uint8_t *const flags = ctx;
    for (size_t i = 0; i < n; i++) flags[items[i].node] &= (uint8_t)~KEYED;
    return 0;
}

static int open_rekey(Search *s, int paged) {
    Open old = s->open;
    /* two passes: the lowest new f first (the sorted runs' buckets count from it), then the entries */
    Rekey r = {s, paged, 0, INFINITY};
    int failed = s->weight == 1.0 ? open_visit(&old, rekey_visit, &r, 0) : 0;
    open_init(&s->open, s->weight, s->h_start, r.lowest);
    r.pass = 1;
    if (!failed) failed = open_visit(&old, rekey_visit, &r, 1);
    open_free(&old);
    /* the KEYED marks off again */
    open_visit(&s->open, unkey_visit, s->st.flags, 0);
    return failed ? -1 : 0;
}

/* The search loop, written once. Called with paged a literal 0 or 1 from two wrappers, so the
 * compiler specialises it. Returns 1 when the goal is reached, 0 when the open list runs dry,
 * 2 when the budget ran out (the open list as it stands: the search can go on), -1 on a Python
 * error (set). The start must be in the open list. */
static inline __attribute__((always_inline)) int run(Search *s, const int paged, uint32_t goal) {
    State *st = &s->st;
    const int64_t gx = s->goal_x, gy = s->goal_y, gz = s->goal_z;
    const int kind = s->kind;
    /* Local copies: stores through the uint8_t state arrays and calls into the open list could
     * alias *s, and would make the compiler reload these in the inner loop. */
    int64_t offset[26];
    double step[26];
    int dxs[26], dys[26], dzs[26];
    memcpy(offset, s->offset, sizeof offset);
    memcpy(step, s->step, sizeof step);
    memcpy(dxs, s->dxs, sizeof dxs);
    memcpy(dys, s->dys, sizeof dys);
    memcpy(dzs, s->dzs, sizeof dzs);
    /* a compare per expansion, not a division */
    long long next_report = (s->expanded / s->progress_every + 1) * s->progress_every;
    const double weight = s->weight;
    Entry e;
    int popped;
    while ((popped = open_pop(&s->open, &e, st->flags)) > 0) {
        const uint32_t node = e.node;
        if (st->flags[node] & CLOSED) continue;
        if (node == goal) return 1;
        if (s->expanded == s->max_expanded && s->max_expanded) { /* 0: no limit */
            if (open_push(&s->open, e) < 0) goto nomem; /* not expanded: it stays open */
            return 2;
        }
        st->flags[node] |= CLOSED;
        if (++s->expanded == next_report) {
            next_report += s->progress_every;
            if (PyErr_CheckSignals() < 0) return -1;
            if (s->progress != Py_None) {
                PyObject *r = PyObject_CallFunction(s->progress, "L", s->expanded);
                if (!r) return -1;
                Py_DECREF(r);
            }
        }
        int64_t cx, cy, cz;
        node_cell(s, node, paged, &cx, &cy, &cz);
        /* Dense nodes and nodes inside their brick reach all 26 neighbours by a fixed offset. */
        int inside = 1;
        uint32_t cache[27];
        if (paged) {
            const unsigned l = node & (PAGE - 1), edge = BRICK - 2;
            inside = (l >> (2 * BRICK_BITS)) - 1 < edge && ((l >> BRICK_BITS) & (BRICK - 1)) - 1 < edge &&
                     (l & (BRICK - 1)) - 1 < edge;
            if (!inside) {
                if (reserve(st, 7) < 0) goto nomem; /* the other bricks around it */
                neighbour_pages(s, node, cache);
            }
        }
        /* after reserve(): no array moves until the next expansion */
        uint8_t *const flags = st->flags, *const parent = st->parent;
        double *const g = st->g;
        const double gc = g[node];
        for (int k = 0; k < 26; k++) {
            const uint32_t nb =
                inside ? (uint32_t)((int64_t)node + offset[k]) : paged_neighbour(node, dxs[k], dys[k], dzs[k], cache);
            const uint8_t f = flags[nb];
            if (f & (BLOCKED | CLOSED)) continue;
            const double ng = gc + step[k];
            if (!(f & SEEN) || ng < g[nb]) {
                flags[nb] = f | SEEN;
                g[nb] = ng;
                parent[nb] = (uint8_t)k;
                const double h = weight * heuristic(kind, gx - (cx + dxs[k]), gy - (cy + dys[k]), gz - (cz + dzs[k]));
                if (open_push(&s->open, (Entry){key_of(ng + h), (float)h, nb}) < 0) goto nomem;
            }
        }
    }
    if (popped < 0) goto nomem;
    return 0;
nomem:
    PyErr_NoMemory();
    return -1;
}

static int run_dense(Search *s, uint32_t goal) { return run(s, 0, goal); }

static int run_paged(Search *s, uint32_t goal) { return run(s, 1, goal); }

/* The start in the open list, then the search, going on with each fallback weight while the
 * budget runs out; the result as run() gives it. */
static int run_stages(Search *s, int paged, uint32_t start, uint32_t goal, const double *fallback, Py_ssize_t nfallback,
                      long long budget) {
    State *st = &s->st;
    st->g[start] = 0.0;
    st->flags[start] |= SEEN;
    st->parent[start] = NO_PARENT;
    const double h = s->weight * s->h_start;
    if (open_push(&s->open, (Entry){key_of(h), (float)h, start}) < 0) goto nomem;
    for (Py_ssize_t stage = 0;; stage++) {
        const int found = paged ? run_paged(s, goal) : run_dense(s, goal);
        if (found != 2 || stage == nfallback) return found;
        s->weight = fallback[stage];
        s->max_expanded = stage + 1 < nfallback ? s->expanded + budget : 0; /* the last one runs to the end */
        if (open_rekey(s, paged) < 0) goto nomem;
    }
nomem:
    PyErr_NoMemory();
    return -1;
}

/* Dense state over the padded grid, the blocked bit set from the column map. */
static int dense_init(Search *s) {
    const int64_t total = (s->nx + 2) * s->PY * s->PZ;
    State *st = &s->st;
    st->flags = malloc((size_t)total);
    st->parent = malloc((size_t)total);
    st->g = malloc((size_t)total * sizeof(double)); /* never cleared: pages of cells never seen stay untouched */
    if (!st->flags || !st->parent || !st->g) return -1;
    memset(st->flags, BLOCKED, (size_t)total);
    const int64_t z0 = s->ground < 0 ? 0 : s->ground < s->nz ? s->ground : s->nz;
    for (int64_t x = 0; x < s->nx; x++)
        for (int64_t y = 0; y < s->ny; y++) {
            uint8_t *col = st->flags + ((x + 1) * s->PY + (y + 1)) * s->PZ + 1;
            memset(col + z0, 0, (size_t)(s->nz - z0));
            const int64_t lo = s->lo[x * s->ny + y], top = s->hi[x * s->ny + y];
            const int64_t hi = top < s->nz ? top : s->nz - 1;
            if (lo <= hi) memset(col + lo, BLOCKED, (size_t)(hi - lo + 1));
            if (s->top) {
                const int64_t ceiling = s->top[x * s->ny + y]; /* the highest allowed cell */
                if (ceiling + 1 < s->nz) memset(col + ceiling + 1, BLOCKED, (size_t)(s->nz - ceiling - 1));
            }
        }
    return 0;
}

/* A uint16 buffer of exactly n items, C-contiguous, native byte order. */
static int get_u16(PyObject *obj, Py_buffer *view, Py_ssize_t n, const char *name) {
    if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return -1;
    const char *fmt = view->format ? view->format : "B";
    if (*fmt == '=' || *fmt == '@' || (*fmt == '<' && PY_LITTLE_ENDIAN) || (*fmt == '>' && PY_BIG_ENDIAN)) fmt++;
    if (view->itemsize != 2 || strcmp(fmt, "H") != 0 || view->len != n * 2) {
        PyErr_Format(PyExc_ValueError, "%s does not match shape: need a C-contiguous uint16 array of nx*ny = %zd",
                     name, n);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static PyObject *py_search(PyObject *self, PyObject *args, PyObject *kwargs) {
    static char *keywords[] = {"lo",        "hi",       "shape",          "ground",      "start", "goal",
                               "heuristic", "progress", "progress_every", "dense_limit", "top",   "weight",
                               "max_expanded", "fallback", NULL};
    PyObject *lo_obj, *hi_obj, *progress, *top_obj = Py_None, *fallback_obj = NULL;
    Py_ssize_t nx, ny, nz, ground, sx, sy, sz, gx, gy, gz, progress_every, dense_limit = DEFAULT_DENSE_LIMIT;
    int kind;
    double weight = 1.0;
    long long max_expanded = 0;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "OO(nnn)n(nnn)(nnn)iOn|n$OdLO", keywords, &lo_obj, &hi_obj, &nx,
                                     &ny, &nz, &ground, &sx, &sy, &sz, &gx, &gy, &gz, &kind, &progress,
                                     &progress_every, &dense_limit, &top_obj, &weight, &max_expanded, &fallback_obj))
        return NULL;

    PyObject *result = NULL;
    double fallback[8];
    Py_ssize_t nfallback = 0;
    if (fallback_obj && fallback_obj != Py_None) {
        PyObject *seq = PySequence_Fast(fallback_obj, "fallback must be a sequence of weights");
        if (!seq) return NULL;
        nfallback = PySequence_Fast_GET_SIZE(seq);
        for (Py_ssize_t i = 0; i < nfallback && i < 8; i++)
            fallback[i] = PyFloat_AsDouble(PySequence_Fast_GET_ITEM(seq, i));
        Py_DECREF(seq);
        if (PyErr_Occurred()) return NULL;
        if (nfallback > 8) {
            PyErr_SetString(PyExc_ValueError, "at most 8 fallback weights");
            return NULL;
        }
        for (Py_ssize_t i = 0; i < nfallback; i++)
            if (!(fallback[i] >= 1.0)) {
                PyErr_SetString(PyExc_ValueError, "every fallback weight must be at least 1");
                return NULL;
            }
    }
    Py_buffer lo_view = {0}, hi_view = {0}, top_view = {0};
    Search s;
    memset(&s, 0, sizeof s);

    if (nx <= 0 || ny <= 0 || nz <= 0) {
        PyErr_SetString(PyExc_ValueError, "shape does not match: every dimension must be positive");
        goto done;
    }
    if (nx >= MAX_XY || ny >= MAX_XY || nz > 0xFFFF) {
        PyErr_SetString(PyExc_ValueError, "grid too large for A*: nx and ny below 16777216, nz at most 65535");
        goto done;
    }
    if (get_u16(lo_obj, &lo_view, nx * ny, "lo") < 0 || get_u16(hi_obj, &hi_view, nx * ny, "hi") < 0) goto done;
    if (top_obj != Py_None && get_u16(top_obj, &top_view, nx * ny, "top") < 0) goto done;
    if (sx < 0 || sy < 0 || sz < 0 || sx >= nx || sy >= ny || sz >= nz || gx < 0 || gy < 0 || gz < 0 || gx >= nx ||
        gy >= ny || gz >= nz) {
        PyErr_SetString(PyExc_ValueError, "start or goal cell outside the grid");
        goto done;
    }
    if (kind != 0 && kind != 1) {
        PyErr_SetString(PyExc_ValueError, "heuristic must be 0 (euclidean) or 1 (octile)");
        goto done;
    }
    if (progress_every <= 0) progress_every = 1 << 18;
    if (!(weight >= 1.0) || max_expanded < 0) {
        PyErr_SetString(PyExc_ValueError, "weight must be at least 1 and max_expanded at least 0");
        goto done;
    }

    s.lo = lo_view.buf, s.hi = hi_view.buf, s.top = top_obj != Py_None ? top_view.buf : NULL;
    s.nx = nx, s.ny = ny, s.nz = nz, s.ground = ground;
    s.PY = ny + 2, s.PZ = nz + 2;
    s.bnx = (nx + BRICK - 1) / BRICK, s.bny = (ny + BRICK - 1) / BRICK, s.bnz = (nz + BRICK - 1) / BRICK;
    s.goal_x = gx, s.goal_y = gy, s.goal_z = gz;
    s.kind = kind, s.progress = progress, s.progress_every = progress_every;
    s.weight = weight, s.max_expanded = max_expanded;
    /* dense node numbers must fit the open list's 4-byte entries too */
    const int paged = nx * ny * nz > dense_limit || (nx + 2) * s.PY * s.PZ >= (int64_t)UINT32_MAX;

    int n = 0;
    for (int dx = -1; dx <= 1; dx++)
        for (int dy = -1; dy <= 1; dy++)
            for (int dz = -1; dz <= 1; dz++) {
                int moved = (dx != 0) + (dy != 0) + (dz != 0);
                if (!moved) continue;
                s.dxs[n] = dx, s.dys[n] = dy, s.dzs[n] = dz;
                s.offset[n] = paged ? (dx * BRICK + dy) * BRICK + dz : (dx * s.PY + dy) * s.PZ + dz;
                s.step[n] = moved == 1 ? 1.0 : moved == 2 ? SQRT2 : SQRT3;
                n++;
            }

    int found = 0;
    uint32_t goal = 0;
    if (!cell_blocked(&s, sx, sy, sz) && !cell_blocked(&s, gx, gy, gz)) {
        s.h_start = heuristic(kind, gx - sx, gy - sy, gz - sz);
        open_init(&s.open, weight, s.h_start, weight * s.h_start);
        if (paged) {
            if (reserve(&s.st, 3) < 0) {
                PyErr_NoMemory();
                goto done;
            }
            memset(s.st.flags, BLOCKED, PAGE); /* the wall */
            s.st.pages = WALL_PAGE + 1;
            const uint32_t start = page_of(&s, sx / BRICK, sy / BRICK, sz / BRICK) * PAGE +
                                   LOCAL(sx % BRICK, sy % BRICK, sz % BRICK);
            goal = page_of(&s, gx / BRICK, gy / BRICK, gz / BRICK) * PAGE + LOCAL(gx % BRICK, gy % BRICK, gz % BRICK);
            found = run_stages(&s, 1, start, goal, fallback, nfallback, max_expanded);
        } else {
            if (dense_init(&s) < 0) {
                PyErr_NoMemory();
                goto done;
            }
            const int64_t start = ((sx + 1) * s.PY + (sy + 1)) * s.PZ + (sz + 1);
            goal = (uint32_t)(((gx + 1) * s.PY + (gy + 1)) * s.PZ + (gz + 1));
            found = run_stages(&s, 0, (uint32_t)start, goal, fallback, nfallback, max_expanded);
        }
        if (found < 0) goto done;
    }

    PyObject *cells = Py_None;
    Py_INCREF(Py_None);
    double cost = found == 2 ? NAN : INFINITY; /* NAN: stopped at max_expanded; INFINITY: no path */
    if (found == 1) {
        Py_ssize_t length = 1;
        for (uint32_t c = goal; s.st.parent[c] != NO_PARENT; c = parent_node(&s, c, paged)) length++;
        Py_DECREF(cells);
        cells = PyList_New(3 * length);
        if (!cells) goto done;
        Py_ssize_t i = length - 1;
        for (uint32_t c = goal;; c = parent_node(&s, c, paged), i--) {
            int64_t x, y, z;
            node_cell(&s, c, paged, &x, &y, &z);
            PyList_SET_ITEM(cells, 3 * i, PyLong_FromLongLong(x));
            PyList_SET_ITEM(cells, 3 * i + 1, PyLong_FromLongLong(y));
            PyList_SET_ITEM(cells, 3 * i + 2, PyLong_FromLongLong(z));
            if (s.st.parent[c] == NO_PARENT) break;
        }
        cost = s.st.g[goal];
    }
    result = Py_BuildValue("NdLd", cells, cost, s.expanded, s.weight);

done:
    state_free(&s.st);
    open_free(&s.open);
    if (lo_view.obj) PyBuffer_Release(&lo_view);
    if (hi_view.obj) PyBuffer_Release(&hi_view);
    if (top_view.obj) PyBuffer_Release(&top_view);
    return result;
}

static PyMethodDef methods[] = {
    {"search", (PyCFunction)(void (*)(void))py_search, METH_VARARGS | METH_KEYWORDS,
     "A* over a 26-connected voxel grid given as a column map."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_astar", "Grid A* core.", -1, methods};

PyMODINIT_FUNC PyInit__astar(void) { return PyModule_Create(&module); }
