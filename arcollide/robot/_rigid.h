/*
 * What the observer kernel's translation units share (arcollide/robot/_rigid.c): the
 * model's constants and the row loops each lane width provides (_rigid_lanes.h).
 */
#ifndef ARCOLLIDE_RIGID_H
#define ARCOLLIDE_RIGID_H

#include <stddef.h>

#define MAX_JOINTS 64

typedef struct {
    double offset[3];
    double turn[3][3];
    int has_unalign;
    double unalign[3][3];
    double mass;
    double com[3];
    double inertia[3][3];
    double reflected;
} joint_const;

typedef struct {
    int n;
    joint_const joints[MAX_JOINTS];
    double base_rot[3][3];
    double base_pos[3];
    double gravity[3];
} rigid_model;

/* The observer terms of `samples` rows of n joints (row-major q, dq in; p, g, ct out). */
void observer_rows_baseline(const rigid_model *model, const double *q, const double *dq, double *p, double *g,
                            double *ct, ptrdiff_t samples);
/* sin and cos of `count` values, as the row loop computes them. */
void sincos_values_baseline(const double *x, double *s, double *c, ptrdiff_t count);

/* Four lanes on AVX2, where the compiler can target it per function (GCC and Clang on
 * x86-64): chosen at run time on a CPU that has it. The same operations on the same
 * values in the same order, without fused multiply-adds: the same results, bit for bit,
 * as the baseline's two lanes (tests/test_robot_dynamics.py checks). */
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define RIGID_HAVE_AVX2 1
void observer_rows_avx2(const rigid_model *model, const double *q, const double *dq, double *p, double *g,
                        double *ct, ptrdiff_t samples);
void sincos_values_avx2(const double *x, double *s, double *c, ptrdiff_t count);
#endif

#endif
