/* plant: the simulated piezoelectric actuator, integrated with SUNDIALS CVODE or, by
 * default, advanced exactly (plant_mechanics_t).
 *
 *   command u (held over one sample, ZOH)
 *     -> amplifier: gain g, first-order bandwidth f_a, output saturation
 *                   va' = 2 pi f_a (sat(g u) - va)
 *     -> hysteresis: Bouc-Wen (seed 000)                          h' = BW(va', h)
 *                    or modified Prandtl-Ishlinskii (seed 001)    h = d va - Gamma[va]
 *     -> stack: m x'' + b x' + k x = k (d va - h)                 (seed 000, eq. of motion)
 *     -> output y = AF x
 *     -> sensor: first-order bandwidth f_s  ys' = 2 pi f_s (y - ys), then offset,
 *                white noise, quantisation (at the sample instants)
 *
 * State [va, x, x', h (, ys)] in SI units; ys only when the sensor has a bandwidth.
 * The command changes only at sample instants, and every CVODE call stops exactly at
 * the next one (CVodeSetStopTime), so no step straddles an input change. Whether the
 * BDF history is restarted there (CVodeReInit) is plant_config_t.solver_restart;
 * bench/plant_speed.c measures each option.
 *
 * Seed 000 .. seed 004: the papers of docs/papers.md; the equations: docs/models.md.
 *
 * Allocation only in plant_create. plant_step does not allocate, print or block.
 * Returns: 0 ok, negative plant_error_t. */
#ifndef PEA_PLANT_H
#define PEA_PLANT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "bouc_wen.h"
#include "prandtl_ishlinskii.h"

typedef enum {
    PLANT_OK = 0,
    PLANT_E_CONFIG = -1,   /* invalid configuration (see plant_config_check) */
    PLANT_E_SOLVER = -3,   /* CVODE failed */
    PLANT_E_INPUT = -4,    /* non-finite command: refused, not integrated */
} plant_error_t;

/* When CVODE's multistep history is restarted (CVodeReInit: order 1, new step). */
typedef enum {
    PLANT_RESTART_EVERY_SAMPLE = 0, /* at every sample instant */
    PLANT_RESTART_ON_CHANGE = 1,    /* only where the held command changes (the RHS jumps);
                                       a constant command continues the history */
    PLANT_RESTART_NEVER = 2,        /* stop at each sample but keep the history across the
                                       jump; a state jump (ideal amplifier) still restarts.
                                       Measured wrong: see bench/plant_speed.c */
} plant_restart_t;

/* CVODE's linear multistep family. */
typedef enum {
    PLANT_METHOD_BDF = 0,           /* backward differentiation, orders 1..5 (stiff) */
    PLANT_METHOD_ADAMS = 1,         /* Adams-Moulton, orders 1..12 (non-stiff) */
} plant_method_t;

/* How a sample is advanced.
 *
 * PLANT_MECHANICS_EXACT: everything but the hysteresis is linear (amplifier, creep,
 * stack, sensor), and within one sample its inputs are the held target sat(g u) and
 * h(t). The linear part is advanced by its exact discretization (matrix exponentials
 * computed at create). Within a sample va(t) = r + (va0 - r) w, w = exp(-2 pi f_a t),
 * moves monotonically, so h(t) is the rate-independent hysteresis of va along that
 * path: Bouc-Wen by bouc_wen_observe (exact for n = 1), MPI by its play and dead-zone
 * operators. h is evaluated at exact_nodes Chebyshev-Lobatto nodes in w and enters the
 * linear part as the polynomial in w through them (exact for each power of w); the
 * only approximation is that interpolation of h, and with hysteresis off the step is
 * exact up to rounding. No CVODE, no resonance to resolve: cost per sample is fixed.
 * PLANT_MECHANICS_CVODE: the whole state vector integrated by CVODE (the reference;
 * the solver_* options below apply to it only). */
typedef enum {
    PLANT_MECHANICS_EXACT = 0,
    PLANT_MECHANICS_CVODE = 1,
} plant_mechanics_t;

/* The hysteresis model when hysteresis_enabled. */
typedef enum {
    PLANT_HYSTERESIS_BOUC_WEN = 0,  /* seed 000: the state h, rate form h' = BW(va', h) */
    PLANT_HYSTERESIS_MPI = 1,       /* seed 001: free stack displacement Gamma[va] (plant_config_t.mpi),
                                       h = d va - Gamma[va] so the stack equation is the same.
                                       The plays act on the continuous amplifier output:
                                       within a sample va is monotone, so Gamma[va(t)] is an
                                       algebraic function of va given the play states at the
                                       sample start, which are advanced at each sample instant
                                       (exact for a monotone input: seed 001 eq. (1)) */
} plant_hysteresis_t;

#define PLANT_CREEP_MAX 4
#define PLANT_EXACT_NODES_MAX 12

typedef struct {
    double sample_period_s;          /* command and sensor period T */
    /* amplifier */
    double amplifier_gain;           /* [V/V] output per command volt (1: the command is the
                                        output setpoint, as in command_t.voltage_V) */
    double amplifier_bandwidth_Hz;   /* first-order; <= 0: ideal (only without hysteresis) */
    double amplifier_min_V;          /* output saturation: g u is clamped to [min, max] */
    double amplifier_max_V;
    /* hysteresis */
    bool hysteresis_enabled;
    plant_hysteresis_t hysteresis_model;
    bouc_wen_params_t bouc_wen;      /* d_m_per_V is also the MPI's reference gain (h = d va -
                                        Gamma) and scales the tolerances */
    pi_config_t mpi;                 /* forward MPI (dead_zone_first false): play thresholds in
                                        V of va, play weights in m/V at the stack, dead-zone
                                        thresholds in m, dead-zone weights [-] (pea_identify's
                                        [mpi] keys) */
    /* stack or stage dynamics */
    double mass_kg;
    double damping_N_s_per_m;
    double stiffness_N_per_m;
    double amplification;            /* [m/m] output displacement per stack displacement */
    /* creep: a sum of first-order elements c_i' = (g_i va - c_i) / tau_i, each adding
     * c_i to the stack's free displacement (k (d va - h + sum c_i) in the force
     * balance). Chosen over the logarithmic law y(t) = y0 (1 + gamma log10(t / t0)):
     * that one is singular at t = 0 and depends on the time since the last input step,
     * so it is no state equation CVODE can integrate through arbitrary inputs; a few
     * first-order elements fit the same decades of creep (Jung & Gweon's linear model).
     * creep_n = 0: none. */
    int creep_n;
    double creep_gain_m_per_V[PLANT_CREEP_MAX];
    double creep_time_constant_s[PLANT_CREEP_MAX];
    int creep_n_time_constants;      /* read with the gains; must equal creep_n */
    /* sensor */
    double sensor_bandwidth_Hz;      /* first-order, on the output displacement; <= 0: ideal */
    double sensor_offset_m;
    double sensor_noise_rms_m;       /* white, Gaussian; 0: none */
    double sensor_resolution_m;      /* quantisation step; 0: none */
    uint64_t noise_seed;             /* same seed, same noise: runs are reproducible */
    /* solver */
    plant_mechanics_t mechanics;
    int exact_nodes;                 /* PLANT_MECHANICS_EXACT: nodes per sample at which h is
                                        evaluated, 2..PLANT_EXACT_NODES_MAX */
    double relative_tolerance;       /* CVODE rtol */
    double absolute_tolerance_m;     /* error allowed per step on the output displacement
                                        AF x; the other states' absolute tolerances are this
                                        one carried through the model's gains (plant.c).
                                        Each state takes the tighter of this and rtol times
                                        its full range; <= 0: the latter only */
    plant_method_t solver_method;    /* Newton iteration, dense analytic Jacobian, either way */
    int max_order;                   /* order limit: BDF 1..5, Adams 1..12 */
    bool stability_limit_detection;  /* CVodeSetStabLimDet */
    plant_restart_t solver_restart;
    bool initial_step_from_previous; /* after a restart, start with the first step that
                                        the previous restart took (CVodeSetInitStep) */
    /* channels: plant_sim runs this many independent copies of this actuator, channel i
     * with noise_seed + i (N actuator and M = N sensor channels, command_t / sensor_t);
     * plant_create builds one and ignores it. 1..PLANT_CHANNELS_MAX. */
    int channels;
} plant_config_t;

/* The true state after the last step. */
#define PLANT_CHANNELS_MAX 8         /* PEA_CHANNELS_MAX of the messages (pea_wire.h) */

typedef struct {
    int64_t sample_index;            /* k: the state is at t = k T */
    double t_s;
    double amplifier_V;
    double stack_m;
    double stack_velocity_m_per_s;
    double hysteresis_m;
    double position_m;               /* AF x, before the sensor */
    double sensor_filtered_m;        /* the sensor's low-passed displacement (position_m
                                        for an ideal sensor), before offset/noise/quantisation */
    double measured_m;               /* sensor output at t */
    double command_V;                /* command held over the last sample, after clamping */
    int64_t solver_steps;            /* CVODE internal steps since create (exact mechanics:
                                        intervals advanced, 1 per sample unless bisected) */
    int64_t clamped_commands;        /* commands whose g u was outside the amplifier limits */
} plant_state_t;

/* CVODE statistics, summed over every call since create (CVodeReInit resets CVODE's
 * own counters; these are not reset). */
typedef struct {
    int64_t samples;                 /* plant_step calls that integrated */
    int64_t steps;                   /* internal steps */
    int64_t rhs_evals;
    int64_t jacobian_evals;
    int64_t linear_setups;           /* LU factorisations */
    int64_t error_test_failures;
    int64_t nonlinear_failures;      /* corrector convergence failures */
    int64_t restarts;                /* CVodeReInit calls */
    int64_t order_reductions;        /* by the stability limit detection */
    double last_step_s;              /* size of the last internal step */
    int last_order;                  /* BDF order of the last internal step */
    int max_steps_in_a_sample;
} plant_solver_stats_t;

/* Defaults: the APA230L of seed 000 with its LA75 amplifier, sampled at 10 kHz. */
void plant_config_default(plant_config_t *cfg);

/* 0 when usable; otherwise PLANT_E_CONFIG, with a one-line reason in why (may be NULL). */
int plant_config_check(const plant_config_t *cfg, char *why, size_t why_bytes);

/* The amplifier output the command u_V asks for: g u, clamped to [min_V, max_V]. */
double plant_amplifier_target_V(const plant_config_t *cfg, double u_V);

typedef struct plant plant_t;

/* NULL on failure (an invalid configuration: plant_config_check's reason; no memory; an
 * integrator that could not be set up), with a one-line reason in why (may be NULL). */
plant_t *plant_create(const plant_config_t *cfg, char *why, size_t why_bytes);
void plant_destroy(plant_t *plant);

/* Integrates one sample period with the command u_V held; g u_V is clamped to the
 * amplifier limits (counted in clamped_commands). A NaN or infinite u_V returns
 * PLANT_E_INPUT and integrates nothing. */
int plant_step(plant_t *plant, double u_V);

const plant_state_t *plant_state(const plant_t *plant);
void plant_solver_stats(const plant_t *plant, plant_solver_stats_t *stats);

/* Names of plant_restart_t values, NULL-terminated, in enum order ("every_sample", ...). */
extern const char *const plant_restart_names[];
extern const char *const plant_method_names[];
extern const char *const plant_mechanics_names[];

#endif
