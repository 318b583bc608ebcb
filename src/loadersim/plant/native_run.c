/* A whole closed-loop run on the kinematic plant in C, for the controllers that have a C kernel
 * (PID, SMC): the loop of `simulation.run_controller`, the controller's `compute`, the
 * reference ξr(t) and its drive-space image, `Plant.step` and the record, with the same
 * floating-point operations in the same order as the Python (controllers/pid.py,
 * controllers/smc.py, constraints.py, trajectory.py, metrics.reached_end), so a run gives the
 * same numbers (tests/test_native.py). Φk⁻¹ is the compiled CasADi function the Python calls
 * (`kinematics.compiled_pose_inverse`), called here through its pointer. `native_run.py` packs
 * the R_ and X_ vectors (their indices are prepended with the others) and runs a chunk of
 * steps per call, so the record is written into buffers of a bounded size.
 *
 * Where the C cannot go on as the Python would (the reference outside the workspace, a
 * non-finite command or tip) it returns NATIVE_RUN_FALLBACK: the caller runs the whole run
 * again in Python, which does what the Python does there (and says what was wrong). */

#define NATIVE_RUN_FALLBACK (-1)
#define NATIVE_RUN_WARNED (-2)

typedef int (*casadi_function)(const double **arg, double **res, long long *iw, double *w, int mem);

/* The compiled Φk⁻¹ as `codegen.CompiledFunction` set it up: its argument and result pointer
 * arrays, work buffers and memory, and the buffers behind arg[0] (ξ) and res[0]. */
typedef struct {
  casadi_function f;
  const double **arg;
  double **res;
  long long *iw;
  double *w;
  int mem;
} compiled_inverse;

/* Trajectory.at_arc of one arc length s [m]: clamped to [0, length], then `_at_one_arc`. */
static void path_pose(const double *r, double s, double pose[3]) {
  int n = (int)r[R_n_arc];
  const double *arc = r + R_arc, *knots = r + R_knots;
  s = min2(max2(s, 0.0), r[R_length]);
  int j = -1;  /* bisect_right(arc, s) - 1 */
  while (j + 1 < n && arc[j + 1] <= s) j++;
  if (j >= n - 1 || arc[j] == s) {
    int i = j < n - 1 ? j : n - 1;
    for (int c = 0; c < 3; c++) pose[c] = knots[3 * i + c];
    return;
  }
  for (int c = 0; c < 3; c++) {
    double a = knots[3 * j + c], b = knots[3 * (j + 1) + c];
    pose[c] = (b - a) / (arc[j + 1] - arc[j]) * (s - arc[j]) + a;
  }
}

/* Reference.drive(t) = Φk⁻¹(ξr(t)); 0 where the Python would not take the compiled answer. */
static int reference_drive(const double *r, const compiled_inverse *inv, double t, double q[3]) {
  double pose[3];
  path_pose(r, t * r[R_speed], pose);
  double *xi = (double *)inv->arg[0];
  for (int c = 0; c < 3; c++) xi[c] = pose[c];
  if (inv->f(inv->arg, inv->res, inv->iw, inv->w, inv->mem) != 0) return 0;
  const double *out = inv->res[0];
  if (out[3] != 1.0) return 0;
  for (int c = 0; c < 3; c++) q[c] = out[c];
  return 1;
}

/* SystemConstraints.apply: the rate limit against the previous command, then the magnitude. */
static void constrain(const double *r, const double raw[3], const double previous[3], double u[3]) {
  for (int i = 0; i < 3; i++)
    u[i] = min2(max2(min2(max2(raw[i], previous[i] + r[R_du_min + i]), previous[i] + r[R_du_max + i]),
                     r[R_u_min + i]), r[R_u_max + i]);
}

static int sign(double x) { return (x > 0) - (x < 0); }

/* PID.compute (Eq. 31): updates the sum and the last error in x; diag = saturated drives. */
static int pid_command(const double *r, double *x, const compiled_inverse *inv, double t, const double q[3],
                       double u[3], double *diag) {
  double q_ref[3], e[3], total[3], raw[3];
  if (!reference_drive(r, inv, t, q_ref)) return 0;
  double kp = r[R_gain], ti = r[R_gain + 1], td = r[R_gain + 2], T = r[R_period];
  for (int i = 0; i < 3; i++) e[i] = q_ref[i] - q[i];
  const double *last = x[X_has_last] != 0.0 ? x + X_last : e;  /* no derivative kick at t = 0 */
  for (int i = 0; i < 3; i++) {
    total[i] = x[X_sum + i] + e[i];
    raw[i] = kp * (e[i] + T / ti * total[i] + td / T * (e[i] - last[i]));
  }
  constrain(r, raw, x + X_previous, u);
  int saturated = 0;
  for (int i = 0; i < 3; i++) {
    int sat = fabs(u[i] - raw[i]) > 1e-12;
    saturated += sat;
    if (r[R_gain + 3] != 0.0 && sat && sign(raw[i] - u[i]) == sign(e[i])) total[i] = x[X_sum + i];  /* anti-windup */
  }
  for (int i = 0; i < 3; i++) {
    x[X_sum + i] = total[i];
    x[X_last + i] = e[i];
  }
  x[X_has_last] = 1.0;
  *diag = saturated;
  return 1;
}

/* SMC.compute (Eq. 39); diag = ‖s‖. */
static int smc_command(const double *r, double *x, const compiled_inverse *inv, double t, const double q[3],
                       double u[3], double *diag) {
  double q_ref[3], q_next[3], s[3], raw[3];
  double c = r[R_gain], mu = r[R_gain + 1], k = r[R_gain + 2], T = r[R_period];
  if (!reference_drive(r, inv, t, q_ref) || !reference_drive(r, inv, t + T, q_next)) return 0;
  double norm = 0.0;
  for (int i = 0; i < 3; i++) {
    s[i] = c * (q_ref[i] - q[i]);  /* Eqs. 32, 34 */
    double feedforward = (q_next[i] - q_ref[i]) / T;  /* Eq. 36 */
    raw[i] = (mu * sign(s[i]) + k * s[i]) / c + feedforward;
    norm = norm + s[i] * s[i];
  }
  constrain(r, raw, x + X_previous, u);
  *diag = sqrt(norm);
  return 1;
}

/* Trajectory.nearest_arc of a finite tip (x, y) [m]. */
static double nearest_arc(const double *r, double px, double py) {
  double best = INFINITY, arc = 0.0;
  for (int i = 0; i < (int)r[R_n_segments]; i++) {
    const double *g = r + R_segments + 6 * i;  /* start (x, y), direction (x, y), start arc, length */
    double rx = px - g[0], ry = py - g[1];
    double along = min2(max2(rx * g[2] + ry * g[3], 0.0), g[5]);
    double ox = rx - along * g[2], oy = ry - along * g[3];
    double d2 = ox * ox + oy * oy;
    if (d2 < best) {
      best = d2;
      arc = g[4] + along;
    }
  }
  return arc;
}

/* Up to `rows` control steps of the run from the state x (X_), each written into row k of the
 * record buffers: t (1), xi and q (3, the state's), u (3), loop opening (1), cylinder forces
 * (2), stop flags (6), the pin and axle loads (NativeMeasurement.loads), body positions
 * (nbody × 3) and quaternions (nbody × 4), the controller's diagnostic (1). `measured` holds
 * the noisy reading (t, ξ, q) the next command is computed from; noise (rows × 6, scaled) is
 * added to the state's ξ and q after each period; ring holds the latency's commands. Returns
 * the rows written (fewer than `rows` once the run has ended: X_done), or a NATIVE_RUN_ code. */
int loadersim_kinematic_run(const mjModel *m, mjData *d, const double *c, unsigned char *snap,
                            const double *external, const double *r, double *x, const void **fn,
                            const double *noise, double *ring, double *measured, double *out, double *loads,
                            double **record, int rows) {
  compiled_inverse inv = {(casadi_function)fn[0], (const double **)fn[1], (double **)fn[2], (long long *)fn[3],
                          (double *)fn[4], (int)r[R_inverse_mem]};
  int nstep = (int)r[R_nstep], latency = (int)r[R_latency], n_loads = (int)r[R_n_loads];
  int kind = (int)r[R_controller], settle = (int)r[R_settle_steps];
  for (int row = 0; row < rows; row++) {
    int k = (int)x[X_step];
    if (k >= (int)r[R_steps] || x[X_done] != 0.0) {
      x[X_done] = 1.0;
      return row;
    }
    double u[3], diag;
    int ok = kind == 1 ? pid_command(r, x, &inv, measured[0], measured + 4, u, &diag)
                       : smc_command(r, x, &inv, measured[0], measured + 4, u, &diag);
    if (!ok || !isfinite(u[0]) || !isfinite(u[1]) || !isfinite(u[2])) return NATIVE_RUN_FALLBACK;
    /* the record: the state at t_k and the command held over [t_k, t_k + T) */
    record[0][row] = measured[0];
    for (int i = 0; i < 3; i++) {
      record[1][3 * row + i] = out[1 + i];
      record[2][3 * row + i] = out[4 + i];
      record[3][3 * row + i] = u[i];
    }
    record[4][row] = out[7];
    record[5][2 * row] = out[8];
    record[5][2 * row + 1] = out[9];
    for (int i = 0; i < 6; i++) record[6][6 * row + i] = out[10 + i];
    memcpy(record[7] + (size_t)n_loads * row, loads, sizeof(double) * n_loads);
    memcpy(record[8] + (size_t)3 * m->nbody * row, d->xpos, sizeof(double) * 3 * m->nbody);
    memcpy(record[9] + (size_t)4 * m->nbody * row, d->xquat, sizeof(double) * 4 * m->nbody);
    record[10][row] = diag;
    /* Plant.step: the command acts latency periods late */
    double applied[3];
    for (int i = 0; i < 3; i++) applied[i] = u[i];
    if (latency > 0) {
      int head = (int)x[X_ring_head];
      for (int i = 0; i < 3; i++) {
        applied[i] = ring[3 * head + i];
        ring[3 * head + i] = u[i];
      }
      x[X_ring_head] = (head + 1) % latency;
    }
    for (int i = 0; i < 3; i++) x[X_previous + i] = u[i];
    x[X_step] = k + 1;
    if (loadersim_kinematic_step(m, d, applied, external, nstep, c, out, loads, snap)) return NATIVE_RUN_WARNED;
    measured[0] = out[0];  /* Plant.measure: the state, plus the noise where there is some */
    for (int i = 0; i < 6; i++) measured[1 + i] = r[R_noisy] != 0.0 ? out[1 + i] + noise[6 * row + i] : out[1 + i];
    if (!isfinite(out[1]) || !isfinite(out[2])) return NATIVE_RUN_FALLBACK;  /* nearest_arc's NumPy branch */
    /* metrics.reached_end on the state's tip, then the settle time */
    if (x[X_reached_at] < 0 && nearest_arc(r, out[1], out[2]) >= r[R_end_arc]) x[X_reached_at] = k + 1;
    if (x[X_reached_at] >= 0 && k + 1 >= (int)x[X_reached_at] + settle) x[X_done] = 1.0;
  }
  return rows;
}
