/* The compiled engine's active-passive training step, written in plain C: the speed floor.
 *
 * bench_tabular.py compiles and runs this to show what the machine allows for the very loop the
 * engine runs (abshape.agents.engine._q_run with two tables, no evaluation): the same
 * xoshiro256** stream, ε-greedy with both candidates drawn and ties broken by reservoir sampling,
 * sampling from the sorted running sums, the kept-potential bonus F = γΦ(s') − Φ(s), the active
 * table without and the passive table with bootstrap at the time limit, linear α and ε, and the
 * per-episode raw and shaped returns. It writes both Q tables so the benchmark can check that
 * they equal the engine's bit for bit (compile with -ffp-contract=off: no fused multiply-adds,
 * as numba).
 *
 * Usage: reference_loop MODEL OUT STEPS TIME_LIMIT GAMMA ALPHA0 ALPHA1 EPS0 EPS1
 *   MODEL: int64 n_states, n_actions, nnz; int64 ptr[S*A+1]; double cum[nnz]; int64 next[nnz];
 *          double reward[nnz]; uint8 terminated[nnz]; double initial_cum[S]; double phi[S];
 *          uint64 rng[4]  (abshape.agents.engine.model_arrays and kernels.seed_state(seed, 0))
 *   OUT:   double q_passive[S*A], q_active[S*A]
 * Prints one JSON object: {"seconds": ..., "steps_per_s": ..., "episodes": ...}.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static uint64_t rng[4];

static inline uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static inline uint64_t rng_next(void) {
    uint64_t result = rotl(rng[1] * 5, 7) * 9, t = rng[1] << 17;
    rng[2] ^= rng[0];
    rng[3] ^= rng[1];
    rng[1] ^= rng[2];
    rng[0] ^= rng[3];
    rng[2] ^= t;
    rng[3] = rotl(rng[3], 45);
    return result;
}

static inline double rng_uniform(void) {
    return (double)(int64_t)(rng_next() >> 11) * (1.0 / 9007199254740992.0);
}

static inline int64_t rng_below(int64_t n) { return (int64_t)(rng_uniform() * (double)n); }

static inline int64_t sample_state(const double *cum, int64_t n) {
    double u = rng_uniform();
    int64_t s = 0;
    while (s < n - 1 && u >= cum[s]) s++;
    return s;
}

static inline double max_row(const double *q) {
    double m = q[0];
    for (int b = 1; b < 4; b++) m = q[b] > m ? q[b] : m;
    return m;
}

static void *read_array(FILE *f, size_t size, size_t count) {
    void *p = malloc(size * count);
    if (p == NULL || fread(p, size, count, f) != count) {
        fprintf(stderr, "reference_loop: model file too short\n");
        exit(2);
    }
    return p;
}

int main(int argc, char **argv) {
    if (argc != 10) {
        fprintf(stderr, "usage: %s MODEL OUT STEPS TIME_LIMIT GAMMA ALPHA0 ALPHA1 EPS0 EPS1\n",
                argv[0]);
        return 2;
    }
    FILE *f = fopen(argv[1], "rb");
    if (f == NULL) { perror(argv[1]); return 2; }
    int64_t *head = read_array(f, 8, 3);
    int64_t ns = head[0], na = head[1], nnz = head[2];
    if (na != 4) { fprintf(stderr, "reference_loop: grids only (4 actions)\n"); return 2; }
    int64_t *ptr = read_array(f, 8, (size_t)(ns * na + 1));
    double *cum = read_array(f, 8, (size_t)nnz);
    int64_t *nxt = read_array(f, 8, (size_t)nnz);
    double *rew = read_array(f, 8, (size_t)nnz);
    uint8_t *term = read_array(f, 1, (size_t)nnz);
    double *init_cum = read_array(f, 8, (size_t)ns);
    double *phi = read_array(f, 8, (size_t)ns);
    uint64_t *words = read_array(f, 8, 4);
    fclose(f);
    for (int i = 0; i < 4; i++) rng[i] = words[i];

    int64_t steps = atoll(argv[3]), time_limit = atoll(argv[4]);
    double gamma = atof(argv[5]), a0 = atof(argv[6]), a1 = atof(argv[7]);
    double e0 = atof(argv[8]), e1 = atof(argv[9]);
    double a_slope = (a1 - a0) / (double)steps, e_slope = (e1 - e0) / (double)steps;
    double *qa = calloc((size_t)(ns * 4), 8), *qp = calloc((size_t)(ns * 4), 8);

    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    int64_t s = sample_state(init_cum, ns), t_ep = 0, episodes = 0;
    double phi_s = phi[s], g_raw = 0.0, g_shaped = 0.0, disc = 1.0, log_sum = 0.0;
    for (int64_t t = 0; t < steps; t++) {
        double alpha = a0 + a_slope * (double)t, eps = e0 + e_slope * (double)t;
        double coin = rng_uniform();
        int64_t explore = rng_below(4);
        const double *row = qa + 4 * s;
        double best = row[0];
        int64_t greedy = 0, ties = 1;
        for (int64_t a = 1; a < 4; a++) {
            if (row[a] > best) { best = row[a]; greedy = a; ties = 1; }
            else if (row[a] == best && rng_below(++ties) == 0) greedy = a;
        }
        int64_t a = coin < eps ? explore : greedy, sa = 4 * s + a;
        double u = rng_uniform();
        int64_t k = ptr[sa], last = ptr[sa + 1] - 1;
        while (k < last && u >= cum[k]) k++;
        int64_t s2 = nxt[k];
        double r = rew[k], phi_s2 = phi[s2];
        int done = term[k];
        t_ep++;
        int trunc = !done && t_ep >= time_limit, end = done || trunc;
        double f_bonus = gamma * phi_s2 - phi_s;                 /* kept potential */
        double boot_a = end ? 0.0 : gamma * max_row(qa + 4 * s2);  /* active: no bootstrap */
        qa[sa] += alpha * (r + f_bonus + boot_a - qa[sa]);
        double boot_p = done ? 0.0 : gamma * max_row(qp + 4 * s2); /* passive: bootstrap */
        qp[sa] += alpha * (r + boot_p - qp[sa]);
        g_raw += disc * r;
        g_shaped += disc * (r + f_bonus);
        disc *= gamma;
        if (end) {
            log_sum += (double)t_ep + g_raw + g_shaped;  /* the episode log, kept live */
            episodes++;
            s = sample_state(init_cum, ns);
            phi_s = phi[s];
            t_ep = 0;
            g_raw = g_shaped = 0.0;
            disc = 1.0;
        } else {
            s = s2;
            phi_s = phi_s2;
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double sec = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);

    FILE *out = fopen(argv[2], "wb");
    if (out == NULL) { perror(argv[2]); return 2; }
    fwrite(qp, 8, (size_t)(ns * 4), out);
    fwrite(qa, 8, (size_t)(ns * 4), out);
    fclose(out);
    printf("{\"seconds\": %.9f, \"steps_per_s\": %.1f, \"episodes\": %lld, \"log_sum\": %.17g}\n",
           sec, (double)steps / sec, (long long)episodes, log_sum);
    return 0;
}
