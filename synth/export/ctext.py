"""What every C export shares: tolerances, compiler flags, C literals, the replay harness's CSV reading.

Kept apart from :mod:`synth.export.c` (the linear laws and the export itself) and
:mod:`synth.export.mpc_c` (the MPC's wrapper and OSQP's code), which both use it.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["REPLAY_TOL_V", "MPC_TIMING_PASSES", "SCALARS", "CFLAGS", "lit", "REPLAY_HELPERS_C", "REPLAY_READ_C"]

# max |u_C - u_verified| a replay may show, V: a double build computes the verified arithmetic (rounding
# only); a float build rounds every coefficient and every product to 24 bits, and its integrator carries
# that rounding through the whole run (the replay is open loop: y comes from the file, nothing corrects it).
# A float law beyond its limit is not written at all (export_c checks it with synth.export.rounding; an MPC by
# building and replaying it). An MPC's QP samples are held to twice the QP's error bound plus this.
REPLAY_TOL_V = {"double": 1e-9, "float": 1e-4}
MPC_TIMING_PASSES = 16  # an MPC replay's timing: runs of the whole trajectory (each step timed alone)
SCALARS = ("double", "float")
CFLAGS = "-std=c99 -O2 -Wall -Wextra -Werror -ffp-contract=off"


def lit(v: float, real: str) -> str:
    """A C literal of ``v``: 17 significant digits (the double exactly); in a float build the float nearest
    ``v`` in the fewest digits that name it (so the compiler's float is numpy's ``float32(v)``, no double rounding)."""
    s = "%.17g" % v if real == "double" else str(np.float32(v))
    if s.lstrip("-") in ("inf", "nan"):
        raise InputError(f"the coefficient {v!r} has no {real} literal (outside the {real} range)")
    if not any(ch in s for ch in ".e"):
        s += ".0"  # "3" would be an int (and "3f" no literal at all)
    return s + ("f" if real == "float" else "")


REPLAY_HELPERS_C = r"""#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "@S@.h"

#define LINE_CHARS 4096

typedef struct {
    double *t, *r, *y, *u;
    size_t n, cap;
} rows_t;

static int push(rows_t *rows, double t, double r, double y, double u)
{
    if (rows->n == rows->cap) {
        size_t cap = rows->cap ? 2 * rows->cap : 4096;
        double *nt = realloc(rows->t, cap * sizeof *nt);
        if (nt) rows->t = nt;
        double *nr = realloc(rows->r, cap * sizeof *nr);
        if (nr) rows->r = nr;
        double *ny = realloc(rows->y, cap * sizeof *ny);
        if (ny) rows->y = ny;
        double *nu = realloc(rows->u, cap * sizeof *nu);
        if (nu) rows->u = nu;
        if (!nt || !nr || !ny || !nu) return -1;
        rows->cap = cap;
    }
    rows->t[rows->n] = t;
    rows->r[rows->n] = r;
    rows->y[rows->n] = y;
    rows->u[rows->n] = u;
    rows->n++;
    return 0;
}

static void chomp(char *line)
{
    size_t k = strlen(line);
    while (k && (line[k - 1] == '\n' || line[k - 1] == '\r' || line[k - 1] == ' ')) line[--k] = '\0';
}

/* want comma-separated numbers; 0 when the line holds exactly that many */
static int numbers(const char *line, double *v, int want)
{
    const char *p = line;
    char *end;
    int i;
    for (i = 0; i < want; i++) {
        v[i] = strtod(p, &end);
        if (end == p) return -1;
        p = end;
        if (i < want - 1) {
            if (*p != ',') return -1;
            p++;
        }
    }
    return *p == '\0' ? 0 : -1;
}

static int by_value(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double elapsed_ns(const struct timespec *a, const struct timespec *b)
{
    return (double)(b->tv_sec - a->tv_sec) * 1e9 + (double)(b->tv_nsec - a->tv_nsec);
}

"""


# the replay harnesses' reading of a scenario CSV (t,r,y,u,u_cmd[,noise]) into `rows`: one text for the linear
# and the MPC harness (each declares path, in, line, cols, lineno, rows and the helpers of REPLAY_HELPERS_C)
REPLAY_READ_C = r"""    if (path != NULL && strcmp(path, "-") != 0) {
        in = fopen(path, "r");
        if (in == NULL) {
            perror(path);
            return 2;
        }
    } else {
        path = "<stdin>";
    }
    if (fgets(line, sizeof line, in) == NULL) {
        fprintf(stderr, "replay: %s: empty, expected the header t,r,y,u,u_cmd\n", path);
        return 2;
    }
    chomp(line);
    if (strcmp(line, "t,r,y,u,u_cmd") == 0) {
        cols = 5;
    } else if (strcmp(line, "t,r,y,u,u_cmd,noise") == 0) {
        cols = 6;
    } else {
        fprintf(stderr, "replay: %s:1: header is '%s', expected t,r,y,u,u_cmd (and optionally ,noise)\n", path, line);
        return 2;
    }
    while (fgets(line, sizeof line, in) != NULL) {
        double v[6];
        lineno++;
        if (strchr(line, '\n') == NULL && !feof(in)) {
            fprintf(stderr, "replay: %s:%ld: line longer than %d characters\n", path, lineno, LINE_CHARS);
            return 2;
        }
        chomp(line);
        if (line[0] == '\0') continue;
        if (numbers(line, v, cols) != 0) {
            fprintf(stderr, "replay: %s:%ld: expected %d comma-separated numbers, found '%s'\n", path, lineno, cols, line);
            return 2;
        }
        /* the measurement the verified controller saw: y + noise (y already holds any output disturbance) */
        if (push(&rows, v[0], v[1], cols == 6 ? v[2] + v[5] : v[2], v[3]) != 0) {
            fprintf(stderr, "replay: out of memory at %s:%ld\n", path, lineno);
            return 2;
        }
    }
    if (in != stdin) fclose(in);
    if (rows.n == 0) {
        fprintf(stderr, "replay: %s: no samples after the header\n", path);
        return 2;
    }
"""
