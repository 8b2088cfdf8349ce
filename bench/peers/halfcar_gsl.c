/* The paper's continuous half-car (the equations of run_continuous in bench/halfcar_scipy.py:
 * docs/design.md §3.3 with the strut law of §3.1, Tables 1 and 2, ideal relief valve) integrated
 * by GSL's gsl_odeiv2 explicit Runge-Kutta steppers with free adaptive steps, for the fair
 * benchmark against compiled peers (bench/peers/run-all, bench/fair.py).
 *
 * Integration: gsl_odeiv2_evolve_apply with gsl_odeiv2_control_standard_new(atol, rtol, 1, 0)
 * (error of component i kept below atol + rtol |y_i|, max norm over the components), restarted
 * at each road corner (the 4 times where a wheel enters or leaves the obstacle): evolve_apply
 * never steps past the segment's end, and the evolve and step objects are reset there. Each
 * segment starts with the initial step of Hairer, Norsett and Wanner (Solving ODEs I, II.4,
 * as SciPy's solve_ivp), 2 right-hand-side evaluations. Every right-hand-side evaluation is
 * counted, GSL's own included (evolve_apply evaluates f at the start of each step, the steppers
 * at the end of each step). Timed (CLOCK_MONOTONIC, best of --repeat) as ours is: the integration
 * and the peaks together (wall_time_s), and the integration alone (integration_wall_time_s).
 *
 * Peaks, read after the integration from the accepted steps (state and derivative at both
 * ends, as GSL computed them) with cubic Hermite interpolation:
 * - heave (state 0) and pitch (state 1): the endpoints and the interior extrema of each step's
 *   Hermite cubic, found analytically (roots of its quadratic derivative);
 * - C.G. acceleration (derivative of state 4: the right-hand side at the Hermite-interpolated
 *   state) and each strut's |F_D| and |dZ| (at the Hermite-interpolated state): the step ends,
 *   and inside each step 8 sub-intervals, refined by golden-section search around the largest
 *   sample to 1e-12 of the step where that sample is within 5 % of the run's peak so far.
 *   The peaks' evaluations of the right-hand side are not counted (they are not the solver's).
 *
 * usage: halfcar_gsl METHOD RTOL ATOL [--repeat N] [--duration S] [--max-step S]
 *   METHOD: rkf45, rkck or rk8pd
 *   --max-step S caps the step; only the reference cross-check uses it, so that the Hermite cubics
 *   (error ~ (omega h)^4 / 384 at the 11 Hz wheel hop) do not limit the peaks it compares.
 * Prints JSON: per scenario and damper the peaks, wall time and right-hand-side evaluations
 * (the run fields of bench/halfcar_scipy.py).
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <gsl/gsl_errno.h>
#include <gsl/gsl_odeiv2.h>

#define DIM 8

static const double PI = 3.14159265358979323846;

/* Table 1 damper. */
static const double RHO = 797.0, AP = 2.0268e-3, AR = 1.2667e-4, AN1 = 1.35e-5, AN2 = 1.35e-5;
static const double CD1 = 0.7, CD2 = 0.7, N_ORIFICES = 2.0;
static const double P0 = 13.7e5, V0 = 1.9e-4, NU = 1.4;
/* Table 2 half-car. */
static const double MS = 240.0, IP = 1230.0, MUF = 36.0, MUR = 35.5;
static const double KSF = 19960.0, KSR = 17550.0, KTF = 175500.0, KTR = 175500.0;
static const double LF = 1.011, LR = 1.803, LI = 0.2524, V = 11.11;
/* Road obstacles: half-round radius, sine-bump length, ramp length; all 0.1524 m high. */
static const double RADIUS = 0.1524, BUMP_LENGTH = 0.9144, RAMP_LENGTH = 0.1524, HEIGHT = 0.1524;

/* Derived damper constants, as in bench/halfcar_scipy.py. */
static double KO, ALPHA, XS;

static void init_constants(void)
{
  const double flow1 = (AP / AN1) * (AP / AN1);
  const double flow2 = (AR / AN2) * (AR / AN2);
  KO = RHO / (2 * N_ORIFICES * N_ORIFICES * CD1 * CD1) * flow1;
  const double lambda = (flow2 / (CD2 * CD2)) / (flow1 / (N_ORIFICES * N_ORIFICES * CD1 * CD1));
  ALPHA = AP + lambda * AR;
  XS = 0.05 * sqrt(1 + 1.4 * 1.4) / 1.4;
}

enum scenario { HALF_ROUND, SINE_BUMP, RAMP, SCENARIOS };
static const char *const SCENARIO_NAMES[SCENARIOS] = {"half-round", "sine-bump", "ramp"};
static const double OBSTACLE_LENGTH[SCENARIOS] = {2 * 0.1524, 0.9144, 0.1524};
enum damper { CONSTANT, SEQUENTIAL, DAMPERS };
static const char *const DAMPER_NAMES[DAMPERS] = {"constant", "sequential"};

typedef struct {
  enum scenario scenario;
  double relief_pa[2]; /* front, rear orifice pressure cap; INFINITY without relief valve */
  long evaluations;
} model;

static double road(enum scenario scenario, double s)
{
  switch (scenario) {
  case HALF_ROUND:
    return (0 <= s && s <= 2 * RADIUS) ? sqrt(fmax(RADIUS * RADIUS - (s - RADIUS) * (s - RADIUS), 0.0)) : 0.0;
  case SINE_BUMP:
    return (0 <= s && s <= BUMP_LENGTH) ? HEIGHT * sin(PI * s / BUMP_LENGTH) : 0.0;
  default:
    return s < 0 ? 0.0 : HEIGHT * fmin(1.0, s / RAMP_LENGTH);
  }
}

static double gas_force(double z)
{
  const double volume = fmax(V0 + AR * z, 1e-3 * V0); /* as the firmware: trial steps may overshoot */
  return P0 * AR * (1 - pow(V0 / volume, NU));
}

static double strut_force(double z, double dz, double relief_pa)
{
  const double p = fmin(fmax(KO * fabs(dz) * dz, -relief_pa), relief_pa);
  return ALPHA * p + gas_force(z);
}

/* The right-hand side; a non-finite derivative (a wild trial step of the quadratic orifice law)
 * is reported as a failure, on which GSL halves the step and tries again. */
static int rhs(double t, const double x[], double f[], void *params)
{
  model *m = params;
  m->evaluations++;
  const double h = x[0], th = x[1], uf = x[2], ur = x[3], vh = x[4], vth = x[5], vuf = x[6], vur = x[7];
  const double zf = h + LF * th - uf, vf = vh + LF * vth - vuf;
  const double zr = h - LR * th - ur, vr = vh - LR * vth - vur;
  const double ff = KSF * zf + strut_force(zf, vf, m->relief_pa[0]);
  const double fr = KSR * zr + strut_force(zr, vr, m->relief_pa[1]);
  const double yf = road(m->scenario, V * t - LI);
  const double yr = road(m->scenario, V * t - LI - (LF + LR));
  f[0] = vh;
  f[1] = vth;
  f[2] = vuf;
  f[3] = vur;
  f[4] = (-ff - fr) / MS;
  f[5] = (-LF * ff + LR * fr) / IP;
  f[6] = (ff - KTF * (uf - yf)) / MUF;
  f[7] = (fr - KTR * (ur - yr)) / MUR;
  for (int i = 0; i < DIM; i++)
    if (!isfinite(f[i]))
      return GSL_EDOM;
  return GSL_SUCCESS;
}

/* The segment ends: the 4 road corners (front and rear wheel entering and leaving the obstacle)
 * in increasing order, then the duration. Returns their number. */
static int segment_ends(enum scenario scenario, double duration, double ends[5])
{
  const double corners[4] = {LI / V, (LI + OBSTACLE_LENGTH[scenario]) / V, (LI + LF + LR) / V,
                             (LI + LF + LR + OBSTACLE_LENGTH[scenario]) / V};
  int n = 0;
  for (int i = 0; i < 4; i++) /* already increasing: the obstacles are shorter than LF + LR */
    if (corners[i] < duration)
      ends[n++] = corners[i];
  ends[n++] = duration;
  return n;
}

/* One accepted step: its ends, the state and derivative at both. */
typedef struct {
  double t0, t1, y0[DIM], f0[DIM], y1[DIM], f1[DIM];
} step_record;

typedef struct {
  step_record *steps;
  size_t len, cap;
} trajectory;

static void record(trajectory *tr, double t0, double t1, const gsl_odeiv2_evolve *e, const double y1[])
{
  if (tr->len == tr->cap) {
    tr->cap = tr->cap ? 2 * tr->cap : 4096;
    tr->steps = realloc(tr->steps, tr->cap * sizeof *tr->steps);
    if (!tr->steps) {
      fprintf(stderr, "halfcar_gsl: out of memory\n");
      exit(1);
    }
  }
  step_record *s = &tr->steps[tr->len++];
  s->t0 = t0;
  s->t1 = t1;
  memcpy(s->y0, e->y0, sizeof s->y0);
  memcpy(s->f0, e->dydt_in, sizeof s->f0);
  memcpy(s->y1, y1, sizeof s->y1);
  memcpy(s->f1, e->dydt_out, sizeof s->f1);
}

static double rms_scaled(const double v[], const double scale[])
{
  double sum = 0;
  for (int i = 0; i < DIM; i++)
    sum += (v[i] / scale[i]) * (v[i] / scale[i]);
  return sqrt(sum / DIM);
}

/* The initial step of Hairer, Norsett and Wanner (as SciPy's select_initial_step). */
static double initial_step(const gsl_odeiv2_system *sys, double t0, const double y0[], double order,
                           double rtol, double atol, double max_step)
{
  double f0[DIM], y1[DIM], f1[DIM], scale[DIM], df[DIM];
  if (sys->function(t0, y0, f0, sys->params) != GSL_SUCCESS)
    return 1e-6;
  for (int i = 0; i < DIM; i++)
    scale[i] = atol + fabs(y0[i]) * rtol;
  const double d0 = rms_scaled(y0, scale), d1 = rms_scaled(f0, scale);
  const double h0 = fmin((d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1, max_step);
  for (int i = 0; i < DIM; i++)
    y1[i] = y0[i] + h0 * f0[i];
  if (sys->function(t0 + h0, y1, f1, sys->params) != GSL_SUCCESS)
    return h0;
  for (int i = 0; i < DIM; i++)
    df[i] = f1[i] - f0[i];
  const double d2 = rms_scaled(df, scale) / h0;
  const double h1 = (d1 <= 1e-15 && d2 <= 1e-15) ? fmax(1e-6, h0 * 1e-3)
                                                 : pow(0.01 / fmax(d1, d2), 1.0 / (order + 1));
  return fmin(fmin(100 * h0, h1), max_step);
}

typedef struct {
  gsl_odeiv2_step *step;
  gsl_odeiv2_control *control;
  gsl_odeiv2_evolve *evolve;
} solver;

/* Integrates one case from the zero state, recording the accepted steps. Returns 0 on success. */
static int integrate(solver *sv, model *m, double rtol, double atol, double duration, double max_step,
                     trajectory *tr)
{
  const gsl_odeiv2_system sys = {rhs, NULL, DIM, m};
  const double order = gsl_odeiv2_step_order(sv->step);
  double ends[5], y[DIM] = {0}, t = 0;
  const int segments = segment_ends(m->scenario, duration, ends);
  tr->len = 0;
  for (int k = 0; k < segments; k++) {
    gsl_odeiv2_evolve_reset(sv->evolve);
    gsl_odeiv2_step_reset(sv->step);
    double h = initial_step(&sys, t, y, order, rtol, atol, fmin(ends[k] - t, max_step));
    while (t < ends[k]) {
      const double t0 = t;
      h = fmin(h, max_step);
      if (gsl_odeiv2_evolve_apply(sv->evolve, sv->control, sv->step, &sys, &t, ends[k], &h, y) != GSL_SUCCESS)
        return 1;
      record(tr, t0, t, sv->evolve, y);
    }
  }
  return 0;
}

/* Cubic Hermite interpolation on a step, at theta in [0, 1], of component i. */
static double hermite(const step_record *s, int i, double theta)
{
  const double h = s->t1 - s->t0, t2 = theta * theta, t3 = t2 * theta;
  return (2 * t3 - 3 * t2 + 1) * s->y0[i] + (t3 - 2 * t2 + theta) * h * s->f0[i] +
         (-2 * t3 + 3 * t2) * s->y1[i] + (t3 - t2) * h * s->f1[i];
}

/* The largest |value| of component i's Hermite cubic on a step: ends and interior extrema. */
static double hermite_peak(const step_record *s, int i)
{
  const double h = s->t1 - s->t0;
  /* d/dtheta of the cubic: a theta^2 + b theta + c. */
  const double a = 6 * s->y0[i] + 3 * h * s->f0[i] - 6 * s->y1[i] + 3 * h * s->f1[i];
  const double b = -6 * s->y0[i] - 4 * h * s->f0[i] + 6 * s->y1[i] - 2 * h * s->f1[i];
  const double c = h * s->f0[i];
  double peak = fmax(fabs(s->y0[i]), fabs(s->y1[i])), roots[2];
  int n = 0;
  if (fabs(a) < 1e-14 * (fabs(b) + fabs(c))) {
    if (b != 0)
      roots[n++] = -c / b;
  } else {
    const double disc = b * b - 4 * a * c;
    if (disc >= 0) {
      /* The numerically stable pair of roots. */
      const double q = -0.5 * (b + copysign(sqrt(disc), b));
      if (q != 0) {
        roots[n++] = q / a;
        roots[n++] = c / q;
      } else {
        roots[n++] = 0;
      }
    }
  }
  for (int r = 0; r < n; r++)
    if (roots[r] > 0 && roots[r] < 1)
      peak = fmax(peak, fabs(hermite(s, i, roots[r])));
  return peak;
}

/* The peaks read by sampled_peak: the C.G. acceleration, then per strut (front, rear) |F_D| and
 * |dZ|, in the order of the JSON. */
enum sampled_quantity { ACCEL, FRONT_FORCE, FRONT_VELOCITY, REAR_FORCE, REAR_VELOCITY, SAMPLED_QUANTITIES };
static const char *const SAMPLED_KEYS[SAMPLED_QUANTITIES] = {
    "peak_heave_accel_m_s2", "struts.front.peak_damper_force_n", "struts.front.peak_relative_velocity_m_s",
    "struts.rear.peak_damper_force_n", "struts.rear.peak_relative_velocity_m_s"};

/* |quantity q| at theta in a step, at the Hermite-interpolated state. */
static double quantity_at(const step_record *s, model *m, enum sampled_quantity q, double theta)
{
  double x[DIM], f[DIM];
  for (int i = 0; i < DIM; i++)
    x[i] = hermite(s, i, theta);
  const int rear = q == REAR_FORCE || q == REAR_VELOCITY;
  const double z = rear ? x[0] - LR * x[1] - x[3] : x[0] + LF * x[1] - x[2];
  const double dz = rear ? x[4] - LR * x[5] - x[7] : x[4] + LF * x[5] - x[6];
  switch (q) {
  case ACCEL:
    rhs(s->t0 + theta * (s->t1 - s->t0), x, f, m);
    return fabs(f[4]);
  case FRONT_FORCE:
  case REAR_FORCE:
    return fabs(strut_force(z, dz, m->relief_pa[rear]));
  default:
    return fabs(dz);
  }
}

/* How far below the running peak a step's largest sample must be for its refinement to be
 * skipped: 8 samples a step put the largest within far less of the step's maximum (the
 * quantities' fastest oscillation, the 11 Hz wheel hop, spans tens of steps); the sweep's peaks
 * are bit for bit those of refining every step. */
static const double REFINE_BELOW_PEAK = 0.05;

/* The largest |quantity q| on a step: the ends and the interior, 8 samples then golden-section
 * search around the largest, unless it is more than REFINE_BELOW_PEAK below `peak` (the run's
 * so far). */
static double sampled_peak(const step_record *s, model *m, enum sampled_quantity q, double peak)
{
  enum { SAMPLES = 8 };
  double values[SAMPLES + 1];
  int best = 0;
  for (int k = 0; k <= SAMPLES; k++)
    values[k] = quantity_at(s, m, q, (double)k / SAMPLES);
  for (int k = 1; k <= SAMPLES; k++)
    if (values[k] > values[best])
      best = k;
  if (values[best] < (1 - REFINE_BELOW_PEAK) * peak)
    return values[best];
  double lo = fmax(best - 1, 0) / SAMPLES, hi = fmin(best + 1, SAMPLES) / SAMPLES;
  const double g = (sqrt(5.0) - 1) / 2;
  double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
  double v1 = quantity_at(s, m, q, x1), v2 = quantity_at(s, m, q, x2);
  while (hi - lo > 1e-12) {
    if (v1 > v2) {
      hi = x2, x2 = x1, v2 = v1;
      x1 = hi - g * (hi - lo), v1 = quantity_at(s, m, q, x1);
    } else {
      lo = x1, x1 = x2, v1 = v2;
      x2 = lo + g * (hi - lo), v2 = quantity_at(s, m, q, x2);
    }
  }
  return fmax(values[best], fmax(v1, v2));
}

/* Every peak of a run from its accepted steps: heave and pitch off each step's Hermite cubics,
 * the sampled quantities by sampled_peak (the model's evaluation counter is left as the
 * integration left it: the peaks' evaluations are not the solver's). */
static void peaks(const trajectory *tr, model *m, double *heave, double *pitch, double sampled[SAMPLED_QUANTITIES])
{
  const long evaluations = m->evaluations;
  *heave = 0, *pitch = 0;
  for (int q = 0; q < SAMPLED_QUANTITIES; q++)
    sampled[q] = 0;
  for (size_t k = 0; k < tr->len; k++) {
    *heave = fmax(*heave, hermite_peak(&tr->steps[k], 0));
    *pitch = fmax(*pitch, hermite_peak(&tr->steps[k], 1));
    for (int q = 0; q < SAMPLED_QUANTITIES; q++)
      sampled[q] = fmax(sampled[q], sampled_peak(&tr->steps[k], m, (enum sampled_quantity)q, sampled[q]));
  }
  m->evaluations = evaluations;
}
static double now_s(void)
{
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void usage(void)
{
  fprintf(stderr, "usage: halfcar_gsl METHOD RTOL ATOL [--repeat N] [--duration S] [--max-step S]\n"
                  "  METHOD: rkf45, rkck or rk8pd\n");
  exit(2);
}

static double parse_positive(const char *text, const char *what)
{
  char *end;
  const double value = strtod(text, &end);
  if (*end != '\0' || !(value > 0) || !isfinite(value)) {
    fprintf(stderr, "halfcar_gsl: %s must be a positive number, not '%s'\n", what, text);
    exit(2);
  }
  return value;
}

int main(int argc, char **argv)
{
  if (argc < 4)
    usage();
  const char *method = argv[1];
  const gsl_odeiv2_step_type *type = !strcmp(method, "rkf45") ? gsl_odeiv2_step_rkf45
                                     : !strcmp(method, "rkck") ? gsl_odeiv2_step_rkck
                                     : !strcmp(method, "rk8pd") ? gsl_odeiv2_step_rk8pd
                                                                : NULL;
  if (!type)
    usage();
  const double rtol = parse_positive(argv[2], "RTOL"), atol = parse_positive(argv[3], "ATOL");
  double duration = 5.0, max_step = INFINITY;
  long repeat = 1;
  for (int i = 4; i < argc; i++) {
    if (!strcmp(argv[i], "--repeat") && i + 1 < argc)
      repeat = (long)parse_positive(argv[++i], "--repeat");
    else if (!strcmp(argv[i], "--duration") && i + 1 < argc)
      duration = parse_positive(argv[++i], "--duration");
    else if (!strcmp(argv[i], "--max-step") && i + 1 < argc)
      max_step = parse_positive(argv[++i], "--max-step");
    else
      usage();
  }
  if (repeat < 1)
    usage();
  /* The peaks are read from dydt_in and dydt_out: the stepper must use and fill both. */
  if (!type->can_use_dydt_in) {
    fprintf(stderr, "halfcar_gsl: stepper %s does not use dydt_in\n", method);
    return 1;
  }
  init_constants();
  /* Failed trial steps are retried by GSL: no abort from its error handler. */
  gsl_set_error_handler_off();

  solver sv = {gsl_odeiv2_step_alloc(type, DIM), gsl_odeiv2_control_standard_new(atol, rtol, 1.0, 0.0),
               gsl_odeiv2_evolve_alloc(DIM)};
  if (!sv.step || !sv.control || !sv.evolve) {
    fprintf(stderr, "halfcar_gsl: GSL could not allocate the solver\n");
    return 1;
  }
  trajectory tr = {NULL, 0, 0};
  printf("{\"tool\": \"gsl\", \"method\": \"%s\", \"rtol\": %.17g, \"atol\": %.17g, \"duration_s\": %.17g, "
         "\"max_step_s\": ",
         method, rtol, atol, duration);
  if (isinf(max_step))
    printf("null, \"runs\": [");
  else
    printf("%.17g, \"runs\": [", max_step);
  for (int sc = 0; sc < SCENARIOS; sc++) {
    for (int d = 0; d < DAMPERS; d++) {
      model m = {sc, {INFINITY, INFINITY}, 0};
      if (d == SEQUENTIAL) {
        m.relief_pa[0] = KSF * XS / ALPHA;
        m.relief_pa[1] = KSR * XS / ALPHA;
      }
      double best = INFINITY, best_integration = INFINITY;
      long evaluations = 0;
      int failed = 0;
      double heave = 0, pitch = 0, sampled[SAMPLED_QUANTITIES] = {0};
      for (long r = 0; r < repeat && !failed; r++) {
        m.evaluations = 0;
        const double start = now_s();
        failed = integrate(&sv, &m, rtol, atol, duration, max_step, &tr);
        best_integration = fmin(best_integration, now_s() - start);
        evaluations = m.evaluations;
        if (failed)
          break;
        peaks(&tr, &m, &heave, &pitch, sampled);
        best = fmin(best, now_s() - start);
      }
      printf("%s{\"scenario\": \"%s\", \"damper\": \"%s\", ", sc + d ? ", " : "", SCENARIO_NAMES[sc],
             DAMPER_NAMES[d]);
      if (failed) {
        printf("\"success\": false}");
        continue;
      }
      printf("\"success\": true, \"wall_time_s\": %.9g, \"integration_wall_time_s\": %.9g, "
             "\"rhs_evaluations\": %ld, \"accepted_steps\": %zu, \"peak_heave_m\": %.17g, \"peak_pitch_rad\": %.17g",
             best, best_integration, evaluations, tr.len, heave, pitch);
      for (int q = 0; q < SAMPLED_QUANTITIES; q++)
        printf(", \"%s\": %.17g", SAMPLED_KEYS[q], sampled[q]);
      printf("}");
    }
  }
  printf("]}\n");
  free(tr.steps);
  gsl_odeiv2_evolve_free(sv.evolve);
  gsl_odeiv2_control_free(sv.control);
  gsl_odeiv2_step_free(sv.step);
  return 0;
}
