/* Tomasi-Kanade orthographic factorization (1992), an outside program for the harness's
 * method=command (docs/comparing.md, "A method in another language").
 *
 *     tomasi_kanade INPUT.npz OUTPUT.npz
 *
 * INPUT is the trial's sequence file (an NPZ archive of .npy arrays; only `tracks`,
 * (M, N, 2) float64 pixels, is read). OUTPUT gets `points3d` (N, 3), `R` (M, 3, 3) and
 * `images` (M, N, 2), the model's images. Exit status 2: input this program refuses
 * (missing or non-finite tracks, a configuration that determines no shape); 1: any other
 * failure. The reason is the last line written to stderr.
 *
 * The steps are those of methods/orthographic.py on methods/core.py, so both give the same
 * numbers up to rounding: the centred measurement matrix W (2M x N), its rank-3 column
 * space U (LAPACK dgesvd), the metric matrix T from u1^T T u1 = u2^T T u2 = 1,
 * u1^T T u2 = 0 per frame (least squares, dgelss), T = A A^T with negative eigenvalues
 * clipped (dsyev), rotations from the rows of U A and their cross product made orthogonal
 * by SVD, then the shape S = M^+ W with M the rotations' first two rows (dgels).
 *
 * NPZ in and out through libzip, NPY parsed and written here (little-endian float64 only;
 * the harness writes nothing else). Build: make (Debian: gcc make liblapacke-dev
 * libzip-dev). */
#include <ctype.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <lapacke.h>
#include <zip.h>

#define RANK_TOL 1e-10 /* s3 / s1 below this: rank < 3 (as methods/core.py) */

static void fail(int status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fputs("tomasi_kanade: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    exit(status);
}

static void *alloc(size_t count, size_t size) {
    void *p = calloc(count ? count : 1, size);
    if (!p) fail(1, "out of memory");
    return p;
}

/* ------------------------------------------------------------------ NPZ and NPY */
typedef struct {
    double *data;
    int ndim;
    size_t shape[3];
    int fortran;
} Array;

/* The bytes of member `name` of the zip archive `path`. */
static unsigned char *read_member(const char *path, const char *name, size_t *size) {
    int err = 0;
    zip_t *za = zip_open(path, ZIP_RDONLY, &err);
    if (!za) {
        zip_error_t e;
        zip_error_init_with_code(&e, err);
        fail(1, "%s: cannot open as an NPZ (zip) archive: %s", path, zip_error_strerror(&e));
    }
    zip_stat_t st;
    if (zip_stat(za, name, 0, &st) != 0 || !(st.valid & ZIP_STAT_SIZE))
        fail(2, "%s: no member %s", path, name);
    zip_file_t *zf = zip_fopen(za, name, 0);
    if (!zf) fail(1, "%s: cannot read %s: %s", path, name, zip_strerror(za));
    unsigned char *buf = alloc(st.size, 1);
    zip_int64_t got = zip_fread(zf, buf, st.size);
    if (got < 0 || (zip_uint64_t)got != st.size) fail(1, "%s: %s is truncated", path, name);
    zip_fclose(zf);
    zip_discard(za);
    *size = st.size;
    return buf;
}

/* A float64 array from the bytes of an .npy file. */
static Array parse_npy(const unsigned char *buf, size_t size, const char *what) {
    if (size < 10 || memcmp(buf, "\x93NUMPY", 6) != 0) fail(2, "%s: not an .npy array", what);
    size_t hlen, start;
    if (buf[6] == 1) {
        hlen = buf[8] | (size_t)buf[9] << 8;
        start = 10;
    } else if ((buf[6] == 2 || buf[6] == 3) && size >= 12) {
        hlen = buf[8] | (size_t)buf[9] << 8 | (size_t)buf[10] << 16 | (size_t)buf[11] << 24;
        start = 12;
    } else {
        fail(2, "%s: unsupported .npy version %d", what, buf[6]);
    }
    if (hlen > size - start) fail(2, "%s: truncated .npy header", what);
    char *h = alloc(hlen + 1, 1);
    memcpy(h, buf + start, hlen);
    if (!strstr(h, "'descr': '<f8'")) fail(2, "%s: expected little-endian float64 ('<f8')", what);
    Array a = {0};
    a.fortran = strstr(h, "'fortran_order': True") != NULL;
    char *s = strstr(h, "'shape': (");
    if (!s) fail(2, "%s: no shape in the .npy header", what);
    s += strlen("'shape': (");
    size_t count = 1;
    for (;;) {
        while (*s == ' ' || *s == ',') s++;
        if (*s == ')') break;
        if (!isdigit((unsigned char)*s) || a.ndim == 3) fail(2, "%s: unexpected shape", what);
        a.shape[a.ndim] = strtoul(s, &s, 10);
        if (a.shape[a.ndim] && count > SIZE_MAX / 8 / a.shape[a.ndim])
            fail(2, "%s: shape too large", what);
        count *= a.shape[a.ndim++];
    }
    free(h);
    if (count * 8 != size - start - hlen) fail(2, "%s: data size does not match its shape", what);
    a.data = alloc(count, sizeof(double));
    memcpy(a.data, buf + start + hlen, count * 8);
    return a;
}

/* An .npy file of C-ordered float64 data. */
static unsigned char *npy(const double *data, int ndim, const size_t *shape, size_t *size) {
    char header[160];
    size_t count = 1;
    int n = snprintf(header, sizeof header, "{'descr': '<f8', 'fortran_order': False, 'shape': (");
    for (int i = 0; i < ndim; i++) {
        n += snprintf(header + n, sizeof header - n, "%zu,%s", shape[i], i + 1 < ndim ? " " : "");
        count *= shape[i];
    }
    n += snprintf(header + n, sizeof header - n, "), }");
    size_t total = (10 + (size_t)n + 1 + 63) / 64 * 64; /* magic, header, '\n': 64-aligned */
    unsigned char *buf = alloc(total + count * 8, 1);
    memcpy(buf, "\x93NUMPY\x01\x00", 8);
    buf[8] = (total - 10) & 0xff;
    buf[9] = (total - 10) >> 8;
    memset(buf + 10, ' ', total - 10);
    memcpy(buf + 10, header, n);
    buf[total - 1] = '\n';
    memcpy(buf + total, data, count * 8);
    *size = total + count * 8;
    return buf;
}

/* Write `count` named .npy buffers as an uncompressed NPZ archive. */
static void write_npz(const char *path, int count, const char **names, unsigned char **bufs,
                      const size_t *sizes) {
    int err = 0;
    zip_t *za = zip_open(path, ZIP_CREATE | ZIP_TRUNCATE, &err);
    if (!za) fail(1, "%s: cannot create the output archive", path);
    for (int i = 0; i < count; i++) {
        zip_source_t *src = zip_source_buffer(za, bufs[i], sizes[i], 0);
        zip_int64_t idx = src ? zip_file_add(za, names[i], src, ZIP_FL_OVERWRITE) : -1;
        if (idx < 0) fail(1, "%s: cannot add %s: %s", path, names[i], zip_strerror(za));
        zip_set_file_compression(za, idx, ZIP_CM_STORE, 0);
    }
    if (zip_close(za) != 0) fail(1, "%s: cannot write: %s", path, zip_strerror(za));
}

/* ------------------------------------------------------------------ factorization */
int main(int argc, char **argv) {
    if (argc != 3) fail(1, "usage: tomasi_kanade INPUT.npz OUTPUT.npz");
    size_t size;
    unsigned char *raw = read_member(argv[1], "tracks.npy", &size);
    Array x = parse_npy(raw, size, "tracks");
    free(raw);
    if (x.ndim != 3 || x.shape[2] != 2) fail(2, "tracks: expected shape (M, N, 2)");
    const int F = (int)x.shape[0], N = (int)x.shape[1], R2 = 2 * F;
    if (F < 3 || N < 4)
        fail(2, "tracks: %d frames x %d points; at least 3 frames and 4 points are needed", F, N);

    /* W (2F x N, row-major: rows x_1, y_1, x_2, ...) centred on each frame's centroid */
    double *cen = alloc(R2, sizeof(double)), *W = alloc((size_t)R2 * N, sizeof(double));
    for (int k = 0; k < F; k++)
        for (int c = 0; c < 2; c++) {
            double *row = W + (size_t)(2 * k + c) * N, sum = 0.0;
            for (int n = 0; n < N; n++) {
                row[n] = x.data[x.fortran ? k + (size_t)F * (n + (size_t)N * c)
                                          : ((size_t)k * N + n) * 2 + c];
                if (!isfinite(row[n]))
                    fail(2, "tracks: frame %d point %d is %s; this program needs complete, "
                            "finite tracks", k, n, isnan(row[n]) ? "missing (NaN)" : "infinite");
                sum += row[n];
            }
            cen[2 * k + c] = sum / N;
            for (int n = 0; n < N; n++) row[n] -= cen[2 * k + c];
        }

    /* 1. the rank-3 column space U of W */
    const int kmin = R2 < N ? R2 : N;
    double *Wc = alloc((size_t)R2 * N, sizeof(double)), *s = alloc(kmin, sizeof(double));
    double *U = alloc((size_t)R2 * kmin, sizeof(double)), *superb = alloc(kmin, sizeof(double));
    memcpy(Wc, W, (size_t)R2 * N * sizeof(double)); /* dgesvd destroys its input */
    if (LAPACKE_dgesvd(LAPACK_ROW_MAJOR, 'S', 'N', R2, N, Wc, N, s, U, kmin, NULL, 1, superb))
        fail(1, "the SVD of W did not converge");
    if (!(s[2] > RANK_TOL * s[0]))
        fail(2, "the centred tracks have rank < 3 (coplanar points or no motion); the shape "
                "is not determined");

    /* 2. T's entries (T00, T11, T22, T01, T02, T12) from 3 constraints per frame */
    static const int TI[6] = {0, 1, 2, 0, 0, 1}, TJ[6] = {0, 1, 2, 1, 2, 2};
    double *A = alloc((size_t)3 * F * 6, sizeof(double)), *b = alloc((size_t)3 * F, sizeof(double));
    for (int k = 0; k < F; k++) {
        const double *u1 = U + (size_t)(2 * k) * kmin, *u2 = U + (size_t)(2 * k + 1) * kmin;
        for (int e = 0; e < 6; e++) {
            const int i = TI[e], j = TJ[e], twice = i != j;
            A[(3 * k) * 6 + e] = u1[i] * u1[j] * (twice ? 2.0 : 1.0);
            A[(3 * k + 1) * 6 + e] = u2[i] * u2[j] * (twice ? 2.0 : 1.0);
            A[(3 * k + 2) * 6 + e] = twice ? u1[i] * u2[j] + u1[j] * u2[i] : u1[i] * u2[i];
        }
        b[3 * k] = b[3 * k + 1] = 1.0;
    }
    double sv[6];
    lapack_int rank = 0;
    if (LAPACKE_dgelss(LAPACK_ROW_MAJOR, 3 * F, 6, 1, A, 6, b, 1, sv, DBL_EPSILON * 3 * F, &rank))
        fail(1, "the metric least squares did not converge");
    if (rank < 6)
        fail(2, "metric constraints: rank %d < 6; the data do not determine the metric matrix",
             (int)rank);
    double T[9];
    for (int e = 0; e < 6; e++) T[TI[e] * 3 + TJ[e]] = T[TJ[e] * 3 + TI[e]] = b[e];
    if (T[0] + T[4] + T[8] < 0)
        for (int i = 0; i < 9; i++) T[i] = -T[i];

    /* 3. T = A A^T, negative eigenvalues clipped: A = V sqrt(w) */
    double w[3], wmax = 0.0;
    if (LAPACKE_dsyev(LAPACK_ROW_MAJOR, 'V', 'U', 3, T, 3, w))
        fail(1, "the eigendecomposition of T did not converge");
    for (int j = 0; j < 3; j++) {
        w[j] = w[j] > 0.0 ? w[j] : 0.0;
        wmax = w[j] > wmax ? w[j] : wmax;
    }
    int positive = 0;
    for (int j = 0; j < 3; j++) positive += w[j] > 1e-12 * (wmax > 1e-300 ? wmax : 1e-300);
    if (positive < 2)
        fail(2, "the metric matrix has fewer than two positive eigenvalues: the shape is "
                "degenerate (collinear)");
    double A3[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) A3[i * 3 + j] = T[i * 3 + j] * sqrt(w[j]);

    /* 4. rotations: rows m1, m2 of M = U A and m1 x m2, made orthogonal (and proper) by SVD */
    double *R = alloc((size_t)F * 9, sizeof(double)), *M = alloc((size_t)R2 * 3, sizeof(double));
    for (int k = 0; k < F; k++) {
        double raw3[9], u[9], vt[9], s3[3], sup[2];
        for (int r = 0; r < 2; r++)
            for (int j = 0; j < 3; j++) {
                const double *ur = U + (size_t)(2 * k + r) * kmin;
                raw3[r * 3 + j] = ur[0] * A3[j] + ur[1] * A3[3 + j] + ur[2] * A3[6 + j];
            }
        raw3[6] = raw3[1] * raw3[5] - raw3[2] * raw3[4];
        raw3[7] = raw3[2] * raw3[3] - raw3[0] * raw3[5];
        raw3[8] = raw3[0] * raw3[4] - raw3[1] * raw3[3];
        if (LAPACKE_dgesvd(LAPACK_ROW_MAJOR, 'A', 'A', 3, 3, raw3, 3, s3, u, 3, vt, 3, sup))
            fail(1, "frame %d: the SVD of its rotation did not converge", k);
        double *Rk = R + (size_t)k * 9, det;
        for (int pass = 0; pass < 2; pass++) {
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++)
                    Rk[i * 3 + j] =
                        u[i * 3] * vt[j] + u[i * 3 + 1] * vt[3 + j] + u[i * 3 + 2] * vt[6 + j];
            det = Rk[0] * (Rk[4] * Rk[8] - Rk[5] * Rk[7]) -
                  Rk[1] * (Rk[3] * Rk[8] - Rk[5] * Rk[6]) +
                  Rk[2] * (Rk[3] * Rk[7] - Rk[4] * Rk[6]);
            if (det > 0) break;
            for (int i = 0; i < 3; i++) u[i * 3 + 2] = -u[i * 3 + 2];
        }
        memcpy(M + (size_t)(2 * k) * 3, Rk, 6 * sizeof(double)); /* 5. M from the rotations */
    }

    /* 6. the shape: S (3 x N) minimizing |M S - W|, in the first 3 rows of W */
    if (LAPACKE_dgels(LAPACK_ROW_MAJOR, 'N', R2, 3, N, M, 3, W, N))
        fail(1, "the shape least squares failed");
    for (int k = 0; k < F; k++) /* dgels overwrote M with its QR factors: copy it back */
        memcpy(M + (size_t)(2 * k) * 3, R + (size_t)k * 9, 6 * sizeof(double));
    double *points = alloc((size_t)N * 3, sizeof(double));
    double *images = alloc((size_t)F * N * 2, sizeof(double));
    for (int n = 0; n < N; n++)
        for (int i = 0; i < 3; i++) points[n * 3 + i] = W[(size_t)i * N + n];
    for (int k = 0; k < F; k++)
        for (int n = 0; n < N; n++)
            for (int c = 0; c < 2; c++) {
                const double *m = M + (size_t)(2 * k + c) * 3, *p = points + (size_t)n * 3;
                images[((size_t)k * N + n) * 2 + c] =
                    cen[2 * k + c] + m[0] * p[0] + m[1] * p[1] + m[2] * p[2];
            }

    const size_t pshape[2] = {(size_t)N, 3}, rshape[3] = {(size_t)F, 3, 3},
                 ishape[3] = {(size_t)F, (size_t)N, 2};
    const char *names[3] = {"points3d.npy", "R.npy", "images.npy"};
    unsigned char *bufs[3];
    size_t sizes[3];
    bufs[0] = npy(points, 2, pshape, &sizes[0]);
    bufs[1] = npy(R, 3, rshape, &sizes[1]);
    bufs[2] = npy(images, 3, ishape, &sizes[2]);
    write_npz(argv[2], 3, names, bufs, sizes);
    return 0;
}
