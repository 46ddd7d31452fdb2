/* Reference A* searches in C for benchmarks/bench_astar.py (built there with gcc -O3).

   The same graph as spraypath's traditional A*: 8-connected, moves cost their length (1, sqrt 2),
   a diagonal needs both orthogonal cells beside it free (no corner cutting), Euclidean h (Eq 2),
   ties in f broken toward the smaller h, a closed node never reopened. Each call allocates and
   pads its own arrays (the grid is padded by one obstacle cell, so neighbours need no bounds
   check) and returns the path length [cells] and the expansions, like the Python call does.

   astar_heap:   a binary min-heap with lazy deletion (push on every improvement, skip stale pops):
                 the textbook implementation; g is written on discovery (no O(map) fill).
   astar_bucket: a bucket queue, buckets 1/4096 cell of f wide in a circular array, each a stack
                 scanned for the exact (f, h) minimum: pops exactly what the heap pops (with a
                 consistent h every open key lies within 2 sqrt 2 of the smallest).

   Both write the path's cells ([x, y], start first) to path_xy (capacity h * w) and return the
   number of path cells (0 = no path). */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct { double f, h; int32_t node; } entry;

static inline int before(const entry *a, const entry *b) {
    return a->f < b->f || (a->f == b->f && a->h < b->h);
}

static void push(entry **heapp, int64_t *size, int64_t *cap, entry e) {
    if (*size == *cap) {
        *cap *= 2;
        *heapp = realloc(*heapp, *cap * sizeof(entry));
    }
    entry *heap = *heapp;
    int64_t i = (*size)++;
    while (i > 0) {
        int64_t p = (i - 1) >> 1;
        if (!before(&e, &heap[p])) break;
        heap[i] = heap[p];
        i = p;
    }
    heap[i] = e;
}

static entry pop(entry *heap, int64_t *size) {
    entry top = heap[0];
    entry last = heap[--(*size)];
    int64_t n = *size, i = 0;
    for (;;) {
        int64_t c = 2 * i + 1;
        if (c >= n) break;
        if (c + 1 < n && before(&heap[c + 1], &heap[c])) c++;
        if (!before(&heap[c], &last)) break;
        heap[i] = heap[c];
        i = c;
    }
    if (n > 0) heap[i] = last;
    return top;
}

static const int DX[8] = {1, 0, -1, 0, 1, -1, -1, 1};
static const int DY[8] = {0, 1, 0, -1, 1, 1, -1, -1};

static uint8_t *pad_grid(const uint8_t *occ, int h, int w) {
    int wp = w + 2, hp = h + 2;
    uint8_t *p = malloc((size_t)wp * hp);
    memset(p, 1, (size_t)wp * hp);
    for (int y = 0; y < h; y++) memcpy(p + (size_t)(y + 1) * wp + 1, occ + (size_t)y * w, w);
    return p;
}

static int64_t write_path(const int32_t *parent, int32_t goal, int wp, int32_t *path_xy) {
    int64_t k = 0;
    for (int32_t v = goal; v != -1; v = parent[v]) k++;
    int64_t n = k;
    for (int32_t v = goal; v != -1; v = parent[v]) {
        k--;
        path_xy[2 * k] = v % wp - 1;
        path_xy[2 * k + 1] = v / wp - 1;
    }
    return n;
}

int64_t astar_heap(const uint8_t *occ, int h, int w, int sx, int sy, int gx, int gy,
                   double *length, int64_t *expanded, int32_t *path_xy) {
    int wp = w + 2;
    int64_t n = (int64_t)wp * (h + 2);
    uint8_t *g0 = pad_grid(occ, h, w);
    uint8_t *state = calloc(n, 1); /* 0 unseen (g not written yet), 1 open, 2 closed */
    double *g = malloc(n * sizeof(double));
    int32_t *parent = malloc(n * sizeof(int32_t));
    int64_t cap = 1024;
    entry *heap = malloc(cap * sizeof(entry));
    int64_t size = 0, nexp = 0, off[8];
    for (int m = 0; m < 8; m++) off[m] = DY[m] * wp + DX[m];
    int32_t s = (sy + 1) * wp + sx + 1, t = (gy + 1) * wp + gx + 1;
    g[s] = 0.0;
    parent[s] = -1;
    state[s] = 1;
    double h0 = sqrt((double)(sx - gx) * (sx - gx) + (double)(sy - gy) * (sy - gy));
    push(&heap, &size, &cap, (entry){h0, h0, s});
    int64_t found = 0;
    while (size > 0) {
        entry e = pop(heap, &size);
        int32_t u = e.node;
        if (state[u] == 2) continue;
        state[u] = 2;
        if (u == t) { found = 1; break; }
        nexp++;
        int ux = u % wp - 1, uy = u / wp - 1;
        for (int m = 0; m < 8; m++) {
            int32_t v = u + off[m];
            if (g0[v] || state[v] == 2) continue;
            double c = 1.0;
            if (m >= 4) {
                if (g0[u + DX[m]] || g0[u + DY[m] * wp]) continue;
                c = M_SQRT2;
            }
            double ng = g[u] + c;
            if (state[v] == 0 || ng < g[v]) {
                state[v] = 1;
                g[v] = ng;
                parent[v] = u;
                int vx = ux + DX[m], vy = uy + DY[m];
                double hv = sqrt((double)(vx - gx) * (vx - gx) + (double)(vy - gy) * (vy - gy));
                push(&heap, &size, &cap, (entry){ng + hv, hv, v});
            }
        }
    }
    int64_t k = 0;
    *length = found ? g[t] : INFINITY;
    *expanded = nexp;
    if (found) k = write_path(parent, t, wp, path_xy);
    free(g0); free(state); free(g); free(parent); free(heap);
    return k;
}

#define NB 32768
#define WIDTH_INV 4096.0

int64_t astar_bucket(const uint8_t *occ, int h, int w, int sx, int sy, int gx, int gy,
                     double *length, int64_t *expanded, int32_t *path_xy) {
    int wp = w + 2;
    int64_t n = (int64_t)wp * (h + 2);
    uint8_t *g0 = pad_grid(occ, h, w);
    uint8_t *state = calloc(n, 1); /* 0 unseen, 1 open, 2 closed */
    double *g = malloc(n * sizeof(double));
    double *fk = malloc(n * sizeof(double));
    double *hk = malloc(n * sizeof(double));
    int32_t *parent = malloc(n * sizeof(int32_t));
    int32_t *nxt = malloc(n * sizeof(int32_t));
    int32_t *prv = malloc(n * sizeof(int32_t));
    int32_t *slot_of = malloc(n * sizeof(int32_t));
    int32_t *head = malloc(NB * sizeof(int32_t));
    for (int i = 0; i < NB; i++) head[i] = -1;
    int64_t off[8], nexp = 0, n_open = 1, cur = 0;
    for (int m = 0; m < 8; m++) off[m] = DY[m] * wp + DX[m];
    int32_t s = (sy + 1) * wp + sx + 1, t = (gy + 1) * wp + gx + 1;
    double h0 = sqrt((double)(sx - gx) * (sx - gx) + (double)(sy - gy) * (sy - gy)), base = h0;
    g[s] = 0.0; fk[s] = h0; hk[s] = h0; parent[s] = -1; state[s] = 1;
    slot_of[s] = 0; head[0] = s; nxt[s] = -1; prv[s] = -1;
    int64_t found = 0;
    while (n_open > 0) {
        while (head[cur & (NB - 1)] == -1) cur++;
        int slot = cur & (NB - 1);
        int32_t u = head[slot];
        for (int32_t v = nxt[u]; v != -1; v = nxt[v])
            if (fk[v] < fk[u] || (fk[v] == fk[u] && hk[v] < hk[u])) u = v;
        if (prv[u] == -1) head[slot] = nxt[u]; else nxt[prv[u]] = nxt[u];
        if (nxt[u] != -1) prv[nxt[u]] = prv[u];
        n_open--;
        state[u] = 2;
        if (u == t) { found = 1; break; }
        nexp++;
        int ux = u % wp - 1, uy = u / wp - 1;
        for (int m = 0; m < 8; m++) {
            int32_t v = u + off[m];
            if (g0[v] || state[v] == 2) continue;
            double c = 1.0;
            if (m >= 4) {
                if (g0[u + DX[m]] || g0[u + DY[m] * wp]) continue;
                c = M_SQRT2;
            }
            double ng = g[u] + c;
            int sl;
            if (state[v] == 0) {
                int vx = ux + DX[m], vy = uy + DY[m];
                double hv = sqrt((double)(vx - gx) * (vx - gx) + (double)(vy - gy) * (vy - gy));
                state[v] = 1; g[v] = ng; parent[v] = u; hk[v] = hv; fk[v] = ng + hv;
                int64_t b = (int64_t)((fk[v] - base) * WIDTH_INV);
                if (b < cur) b = cur;
                sl = b & (NB - 1);
                n_open++;
            } else if (ng < g[v]) {
                g[v] = ng; parent[v] = u; fk[v] = ng + hk[v];
                int64_t b = (int64_t)((fk[v] - base) * WIDTH_INV);
                if (b < cur) b = cur;
                sl = b & (NB - 1);
                int old = slot_of[v];
                if (sl == old) continue;
                if (prv[v] == -1) head[old] = nxt[v]; else nxt[prv[v]] = nxt[v];
                if (nxt[v] != -1) prv[nxt[v]] = prv[v];
            } else {
                continue;
            }
            slot_of[v] = sl;
            nxt[v] = head[sl];
            prv[v] = -1;
            if (head[sl] != -1) prv[head[sl]] = v;
            head[sl] = v;
        }
    }
    int64_t k = 0;
    *length = found ? g[t] : INFINITY;
    *expanded = nexp;
    if (found) k = write_path(parent, t, wp, path_xy);
    free(g0); free(state); free(g); free(fk); free(hk); free(parent); free(nxt); free(prv);
    free(slot_of); free(head);
    return k;
}
