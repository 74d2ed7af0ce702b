/* The compiled step of dualarm_gym's environments: the same equations as the numpy reference
 * (dualarm_gym/controller.py, robot.py, tasks.py, envs/dual_arm_env.py), with no Python call inside
 * an environment step. This is the product; the numpy code is its plainly written test oracle.
 *
 * One environment step: read the residual-gain action, advance the task's target, run
 * `n_substeps` physics steps with the robot side (user torque held plus `qfrc_bias`) and the
 * user controller (eq. 14) at the first of them, then measure the tool wrench, observe, and score.
 *
 * The context struct is declared once, in DAG_FIELDS; Python builds its ctypes mirror from the
 * field table that dag_field() exports, so the two layouts cannot drift apart.
 *
 * Built by dualarm_gym/native/library.py against the installed MuJoCo's own headers and library.
 * No -ffast-math: IEEE arithmetic, so runs are reproducible.
 */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

/* Sizes, status codes, observation entries (OBS_*), step outputs (OUT_*) and reward terms (W_*)
 * come from the tables in dualarm_gym/layout.py, which writes this header at build time. */
#include "dualarm_layout.h"

#define DAG_ABI 7

/* X(kind, type, name, count): kind P pointer, I int, D double, F float */
#define DAG_FIELDS(X)                                                                            \
  /* set once by Python */                                                                     \
  X(P, const mjModel*, m, 1)                                                                   \
  X(P, mjData*, d, 1)                                                                          \
  X(P, double*, noise, 1)      /* (noise_len, DAG_NOISE_COLUMNS) random block, owned by Python */ \
  X(P, const mjModel*, m_dyn, 1) /* the robot's own dynamics model (NULL: the true one) */    \
  X(P, mjData*, d_dyn, 1)                                                                      \
  X(P, const mjModel*, m_kin, 1) /* the controller's own kinematic model (NULL: the true one) */ \
  X(P, mjData*, d_kin, 1)                                                                      \
  X(I, int, n, 1)              /* controlled columns */                                        \
  X(I, int, n_substeps, 1)                                                                     \
  X(I, int, mode_jr, 1)        /* 1: J_R, 0: J'_R */                                           \
  X(I, int, mobile, 1)                                                                         \
  X(I, int, force_axis, 1)                                                                     \
  X(I, int, ref_ee, 1)                                                                         \
  X(I, int, tool_ee, 1)                                                                        \
  X(I, int, tool_ft, 1)                                                                        \
  X(I, int, tool_body, 1)                                                                      \
  X(I, int, force_adr, 1)                                                                      \
  X(I, int, torque_adr, 1)                                                                     \
  X(I, int, ref_col0, 1)       /* the reference side's model dofs: [ref_col0, ref_col1) */     \
  X(I, int, ref_col1, 1)                                                                       \
  X(I, int, n_tool_base, 1)                                                                    \
  X(I, int, tool_base_cols, 3)                                                                 \
  X(I, int, n_base, 1)                                                                         \
  X(I, int, base_dofs, 6)                                                                      \
  X(I, int, base_qpos, 6)                                                                      \
  X(I, int, dofs, DAG_MAXN)    /* model dof of each column */                                  \
  X(I, int, actuators, DAG_MAXN)                                                               \
  X(I, int, qpos_idx, DAG_MAXN)                                                                \
  X(I, int, max_steps, 1)                                                                      \
  X(I, int, tool_geom, 1)                                                                      \
  X(I, int, n_surface, 1)                                                                      \
  X(I, int, surface_geoms, DAG_MAXSURF)                                                        \
  X(I, int, n_obs, 1)                                                                          \
  X(I, int, obs_off, DAG_NOBS_ENTRIES) /* start of each observation entry (layout.py) */         \
  X(I, int, noise_len, 1)      /* rows of `noise`; 0: no random parts in a reading */          \
  /* the robot side (robot.RobotConfig; robot.RobotSide is the numpy reference) */             \
  X(I, int, delay, 1)          /* command delay [control cycles] */                            \
  X(I, int, fric_on, 1)        /* the Stribeck term of the joint friction */                   \
  X(I, int, arm_site, 2)       /* each arm's tool-centre-point site */                         \
  X(I, int, arm_n, 2)          /* each arm's joints (7 for the LWR), at most DAG_MAXARM */     \
  X(I, int, arm_dofs, 2 * DAG_MAXARM) /* each arm's model dofs, DAG_MAXARM apart */            \
  X(I, int, arm_cols, 2 * DAG_MAXARM) /* their places among the columns */                     \
  X(D, double, cart_xi, 1)     /* Cartesian damping ratio; 0: off */                           \
  X(D, double, cart_k, 6)      /* the stiffness the damping design uses */                     \
  X(D, double, ft_alpha, 1)    /* F/T low-pass filter coefficient per physics step; 0: off */  \
  X(D, double, fric_drop, DAG_MAXARM) /* breakaway minus Coulomb friction per arm joint [Nm] */ \
  X(D, double, fric_vs, 1)     /* Stribeck velocity [rad/s] */                                 \
  X(D, double, ft_bias0, 6)    /* the F/T bias at the start (a randomised condition), S2 */    \
  X(I, int, bias_on, 1)        /* add the bias to readings that have no random parts */        \
  X(I, int, tare_n, 1)         /* readings the F/T tare averages; 0: no tare */                \
  X(I, int, force_feedforward, 1)                                                              \
  X(I, int, inertia_shaping, 1)                                                                \
  X(I, int, null_ki_any, 1)                                                                    \
  X(I, int, null_static, 1)    /* 1: eq. (14)'s printed projector; 0: dynamically consistent */ \
  X(I, int, force_law, 1)      /* FORCE_LAW_*: the PI law or the adaptive one (layout.py) */ \
  X(D, double, aim_force_gain, 1) /* the adaptive impedance's settings: AdaptiveImpedanceGains */ \
  X(D, double, aim_damping, 1)                                                                 \
  X(D, double, aim_rate, 1)                                                                    \
  X(D, double, ind_forgetting, 1) /* the indirect law's settings: AdaptiveForceGains */      \
  X(D, double, ind_k_prior, 1)                                                                  \
  X(D, double, ind_k_min, 1)                                                                    \
  X(D, double, ind_k_max, 1)                                                                    \
  X(D, double, ind_p0, 1)                                                                       \
  X(D, double, ind_kp, 1)                                                                       \
  X(D, double, ind_kd, 1)                                                                       \
  X(D, double, ind_contact_threshold, 1)                                                        \
  X(D, double, ind_approach_speed, 1)                                                           \
  X(I, int, ind_adapt, 1)                                                                       \
  X(D, double, weight, 3)      /* the tool's weight m g [N], world */                          \
  X(D, double, dt, 1)          /* control period [s] */                                        \
  X(I, int, n_action, 1)       /* entries of this env's action (its action_mode) */          \
  X(D, double, action_map, DAG_NEFFECT * DAG_MAXACTION) /* effects = map . action (layout) */ \
  X(D, double, max_joint_speed, 1)                                                             \
  X(D, double, reward_weights, DAG_NREWARD)                                                    \
  X(D, double, motion_scale, 1) /* relative error that costs one unit of motion reward [m] */  \
  X(I, int, reward_contact, 1) /* 1: the reward scores MuJoCo's contact force, 0: the reading */ \
  /* the objective (tasks.Objective, resolved by StepSpec.context_fields) */                   \
  X(D, double, reward_after, 1) /* the force and motion terms count at t > this [s] */         \
  X(D, double, force_unit, 1)  /* the force error's unit [N] */                                \
  X(D, double, force_cap, 1)   /* the cap of the squared force error, in force_unit^2 */       \
  X(D, double, force_limit, 1) /* the press above which the overforce term counts [N] */       \
  X(I, int, loss_steps, 1)     /* steps out of contact in the window that end it; 0: never */  \
  X(D, double, end_penalty, 1) /* the reward of each step an ended episode no longer has */    \
  X(D, double, kp, 6)                                                                          \
  X(D, double, kd, 6)                                                                          \
  X(D, double, kf, 1)                                                                          \
  X(D, double, kf_i, 1)                                                                        \
  X(D, double, kd_force, 1)                                                                    \
  X(D, double, integral_limit, 1)                                                              \
  X(D, double, null_kp, 6)                                                                     \
  X(D, double, null_kd, 6)                                                                     \
  X(D, double, null_ki, 6)                                                                     \
  X(D, double, base_kp, 6)                                                                     \
  X(D, double, base_kd, 6)                                                                     \
  X(D, double, base_home, 6)                                                                   \
  /* the task: its target table (tasks.Task.target_table), one row per control step, owned by   \
     Python and set at each reset; the start orientations; its success (tasks.Success) */       \
  X(P, double*, targets, 1)    /* (n_targets, DAG_NTARGET) */                                  \
  X(I, int, n_targets, 1)                                                                      \
  X(D, double, r_rel0, 9)                                                                      \
  X(I, int, success_site, 1)   /* the site that must reach the box; -1: no success */          \
  X(I, int, success_frame, 1)  /* the site whose frame the box is in */                        \
  X(D, double, success_low, 3)                                                                 \
  X(D, double, success_high, 3)                                                                \
  X(D, double, obs_low, DAG_MAXOBS)                                                            \
  X(D, double, obs_high, DAG_MAXOBS)                                                           \
  /* state */                                                                                  \
  X(I, int, step_count, 1)                                                                     \
  X(I, int, fresh, 1)          /* kinematics of mj_step1 are current for this state */         \
  X(I, int, noise_i, 1)                                                                        \
  X(I, int, loss_count, 1)     /* consecutive steps out of contact in the scored window */     \
  X(D, double, integral, 1)                                                                    \
  X(D, double, null_integral, 6)                                                               \
  X(D, double, aim_phi, 1)     /* the adaptive impedance's Phi (AdaptiveImpedanceLaw.phi) */  \
  /* the indirect law's state (AdaptiveForceLaw): theta = [k, b], P, origin, reference, flags */ \
  X(D, double, ind_th, 2)                                                                       \
  X(D, double, ind_p, 3)        /* P00, P01, P11 */                                             \
  X(D, double, ind_xc, 1)                                                                       \
  X(D, double, ind_ref, 1)                                                                      \
  X(I, int, ind_started, 1)                                                                     \
  X(I, int, ind_has, 1)                                                                         \
  X(D, double, tau, DAG_MAXN)  /* the user torque of the last update */                         \
  X(D, double, tau_active, DAG_MAXN) /* with a delay: the user torque applied now */           \
  X(D, double, tau_next, DAG_MAXN)   /* and the one that takes over at substep switch_at */    \
  X(D, double, queue, DAG_MAXDELAY * DAG_MAXN) /* commands on their way */                     \
  X(I, int, switch_at, 1)                                                                      \
  X(I, int, jitter, 1)         /* physics steps the next command comes late */                 \
  X(D, double, ft_state, 6)    /* the F/T filter's state: force, torque (sensor frame) */      \
  X(D, double, ft_bias, 6)     /* the F/T bias (a random walk), S2 coordinates */              \
  X(I, int, tare_count, 1)     /* readings the tare has taken in so far */                     \
  X(D, double, tare_sum, 6)    /* their sum, S2 coordinates */                                 \
  X(D, double, damp_mat, 2 * DAG_MAXARM * DAG_MAXARM) /* per arm its na x na J^T D J */      \
  X(D, double, bias_err, DAG_MAXN) /* the robot model's bias error of this cycle */            \
  X(D, double, wrench, 6)      /* measured tool wrench, S2 coordinates */                      \
  X(D, double, t_p_rel, 3)     /* the target */                                                \
  X(D, double, t_v_rel, 3)                                                                     \
  X(D, double, t_force, 1)                                                                     \
  X(D, double, t_p_null, 3)                                                                    \
  X(D, double, t_phase, 2)     /* the observed phase's sine and cosine */                      \
  X(D, double, t_r_null, 9)    /* the null-space orientation target (world, by rows) */        \
  X(D, double, action, DAG_MAXACTION) /* in: the policy's action (n_action entries) */        \
  X(D, double, effect, DAG_NEFFECT) /* what the action changes in this update (layout.py) */  \
  X(D, double, out, DAG_NOUT)  /* out: reward, its terms and the info values */                \
  X(D, double, obs64, DAG_MAXOBS)                                                              \
  X(F, float, obs, DAG_MAXOBS) /* out: the observation */                                      \
  /* relative state of the last dag_relative_state call */                                     \
  X(D, double, p_rel, 3)                                                                       \
  X(D, double, r_rel, 9)                                                                       \
  X(D, double, p_2, 3)         /* S2's world position and orientation */                       \
  X(D, double, r_2, 9)                                                                         \
  X(D, double, ind_xprev, 1)    /* the adaptive law's position of the last update */            \
  X(D, double, lam_chol, 36)                                                                   \
  /* scratch, allocated by dag_init */                                                         \
  X(P, double*, jw, 1)         /* (4, 3, nv): reference lin, ang; tool lin, ang (world) */     \
  X(P, double*, full, 1)       /* (6, nv) relative Jacobian, model order */                    \
  X(P, double*, minv_jt, 1)    /* (6, nv) M^-1 J^T, as rows */                                 \
  X(P, double*, tau_full, 1)   /* (nv) */                                                      \
  X(P, double*, tau0, 1)       /* (nv) */                                                      \
  X(P, double*, fullm, 1)      /* (nv, nv) the mass matrix, for the Cartesian damping */       \
  X(P, double*, jd, 1)         /* (6, nv) an arm's site Jacobian */                            \
  X(P, double*, bias_dyn, 1)   /* (nv) the robot model's bias forces */

#define DAG_DECLARE(kind, type, name, count) type name[count];
typedef struct {
  DAG_FIELDS(DAG_DECLARE)
} dag_ctx;

/* the field table */
#define DAG_ENTRY(kind, type, name, count) {#name, #kind, count, offsetof(dag_ctx, name)},
typedef struct {
  const char* name;
  const char* kind;
  int count;
  size_t offset;
} dag_field_info;
static const dag_field_info DAG_TABLE[] = {DAG_FIELDS(DAG_ENTRY)};

int dag_abi(void) { return DAG_ABI; }
int dag_mj_version(void) { return mjVERSION_HEADER; }
size_t dag_sizeof(void) { return sizeof(dag_ctx); }
int dag_nfields(void) { return (int)(sizeof(DAG_TABLE) / sizeof(DAG_TABLE[0])); }

/* Field i's name, kind and count; returns its offset, or -1 past the end. */
long dag_field(int i, const char** name, const char** kind, int* count) {
  if (i < 0 || i >= dag_nfields()) return -1;
  *name = DAG_TABLE[i].name;
  *kind = DAG_TABLE[i].kind;
  *count = DAG_TABLE[i].count;
  return (long)DAG_TABLE[i].offset;
}

/* ---- scratch ---- */
int dag_init(dag_ctx* c) {
  int nv = c->m[0]->nv;
  c->jw[0] = calloc(12 * (size_t)nv, sizeof(double));
  c->full[0] = calloc(6 * (size_t)nv, sizeof(double));
  c->minv_jt[0] = calloc(6 * (size_t)nv, sizeof(double));
  c->tau_full[0] = calloc((size_t)nv, sizeof(double));
  c->tau0[0] = calloc((size_t)nv, sizeof(double));
  c->fullm[0] = calloc((size_t)nv * (size_t)nv, sizeof(double));
  c->jd[0] = calloc(6 * (size_t)nv, sizeof(double));
  c->bias_dyn[0] = calloc((size_t)nv, sizeof(double));
  return (c->jw[0] && c->full[0] && c->minv_jt[0] && c->tau_full[0] && c->tau0[0] && c->fullm[0] && c->jd[0] &&
          c->bias_dyn[0])
             ? 0
             : -1;
}

void dag_free(dag_ctx* c) {
  free(c->jw[0]);
  free(c->full[0]);
  free(c->minv_jt[0]);
  free(c->tau_full[0]);
  free(c->tau0[0]);
  free(c->fullm[0]);
  free(c->jd[0]);
  free(c->bias_dyn[0]);
  c->jw[0] = c->full[0] = c->minv_jt[0] = c->tau_full[0] = c->tau0[0] = NULL;
  c->fullm[0] = c->jd[0] = c->bias_dyn[0] = NULL;
}

/* ---- small helpers (row-major 3x3) ---- */

/* 0.5 vee(D R^T - R D^T): the orientation error taking r to r_des (controller.rotation_error) */
static void rotation_error(double res[3], const double r_des[9], const double r[9]) {
  double m[9];
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      m[3 * i + j] = r_des[3 * i] * r[3 * j] + r_des[3 * i + 1] * r[3 * j + 1] + r_des[3 * i + 2] * r[3 * j + 2];
  res[0] = 0.5 * (m[7] - m[5]);
  res[1] = 0.5 * (m[2] - m[6]);
  res[2] = 0.5 * (m[3] - m[1]);
}

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* ---- the adaptive impedance along the force axis (force_adaptation.AdaptiveImpedanceLaw) ---- */
static void adaptive_impedance(dag_ctx* c, double v, double f_meas, double f_des, double force_factor,
                               double damping_factor, double rate_factor, double* accel, double* force) {
  double err = f_des - f_meas;
  *accel = c->aim_damping[0] * damping_factor * (c->aim_phi[0] - v);
  *force = f_meas + (1.0 + c->aim_force_gain[0] * force_factor) * err;
  c->aim_phi[0] += c->aim_rate[0] * rate_factor * c->dt[0] * err;
}

/* ---- the indirect adaptive force law along the force axis (force_adaptation.AdaptiveForceLaw) ---- */
static void indirect_reset(dag_ctx* c) {
  c->ind_th[0] = c->ind_k_prior[0];
  c->ind_th[1] = 0.0;
  c->ind_p[0] = c->ind_p0[0];
  c->ind_p[1] = 0.0;
  c->ind_p[2] = c->ind_p0[0];
  c->ind_has[0] = 0;
  c->ind_started[0] = 0;
  c->ind_xc[0] = 0.0;
  c->ind_ref[0] = 0.0;
}

/* AdaptiveForceLaw._rls: one RLS step with forgetting on f = theta . [x - x_c, 1] */
static void indirect_rls(dag_ctx* c, double x, double f) {
  double lam = c->ind_forgetting[0], p0 = c->ind_p0[0];
  double* th = c->ind_th;
  double* P = c->ind_p;
  double ph0 = x - c->ind_xc[0], ph1 = 1.0;
  double pp0 = P[0] * ph0 + P[1] * ph1;
  double pp1 = P[1] * ph0 + P[2] * ph1;
  double den = lam + ph0 * pp0 + ph1 * pp1;
  double g0 = pp0 / den, g1 = pp1 / den;
  double err = f - (th[0] * ph0 + th[1] * ph1);
  th[0] += g0 * err;
  th[1] += g1 * err;
  P[0] = (P[0] - g0 * pp0) / lam;
  P[1] = (P[1] - g0 * pp1) / lam;
  P[2] = (P[2] - g1 * pp1) / lam;
  if (P[0] > p0) {
    P[1] *= sqrt(p0 / P[0]);
    P[0] = p0;
  }
  if (P[2] > p0) {
    P[1] *= sqrt(p0 / P[2]);
    P[2] = p0;
  }
  double k = fmin(fmax(th[0], c->ind_k_min[0]), c->ind_k_max[0]);
  th[1] += (th[0] - k) * ph0;
  th[0] = k;
}

/* AdaptiveForceLaw.update: the axis's acceleration term and feedforward force */
static void indirect_update(dag_ctx* c, double x, double v, double f_meas, double f_des, double kp_factor,
                            double kd_factor, double* accel, double* force) {
  if (!c->ind_started[0]) {
    c->ind_started[0] = 1;
    c->ind_ref[0] = x;
    if (!c->ind_has[0]) c->ind_xc[0] = x;
  }
  int in_contact = -f_meas > c->ind_contact_threshold[0];
  if (in_contact && !c->ind_has[0]) {
    c->ind_has[0] = 1;
    c->ind_xc[0] = x;
  }
  if (in_contact && c->ind_adapt[0]) indirect_rls(c, x, f_meas);
  if (c->ind_has[0]) {
    double k = c->ind_th[0];
    double x_e = c->ind_xc[0] - c->ind_th[1] / k;
    c->ind_ref[0] = x_e + f_des / k;
    *force = f_des;
  } else {
    c->ind_ref[0] -= c->ind_approach_speed[0] * c->dt[0];
    *force = 0.0;
  }
  *accel = c->ind_kp[0] * kp_factor * (c->ind_ref[0] - x) - c->ind_kd[0] * kd_factor * v;
}

/* ---- the task's target at control step `step`: its table's row (tasks.Task.target_table);
   past the table's end (stepping on after the time limit) the last row holds ---- */
void dag_target(dag_ctx* c, int step) {
  int last = c->n_targets[0] - 1;
  const double* row = c->targets[0] + (size_t)DAG_NTARGET * (step < last ? step : last);
  for (int i = 0; i < 3; i++) {
    c->t_p_rel[i] = row[TGT_P_REL + i];
    c->t_v_rel[i] = row[TGT_V_REL + i];
    c->t_p_null[i] = row[TGT_P_NULL + i];
  }
  c->t_force[0] = row[TGT_FORCE];
  c->t_phase[0] = row[TGT_PHASE];
  c->t_phase[1] = row[TGT_PHASE + 1];
  for (int i = 0; i < 9; i++) c->t_r_null[i] = row[TGT_R_NULL + i];
}

/* The model and data the user side's kinematics come from (DualArmEnv._controller_kinematics):
   the physics' own, or, with a base calibration error, the controller's own kinematic model
   brought to the physics' joint positions (with_com: also the quantities Jacobians need). */
static const mjData* controller_kinematics(dag_ctx* c, const mjModel** m, int with_com) {
  if (!c->m_kin[0]) {
    *m = c->m[0];
    return c->d[0];
  }
  const mjModel* mk = c->m_kin[0];
  mjData* dk = c->d_kin[0];
  mju_copy(dk->qpos, c->d[0]->qpos, mk->nq);
  mj_kinematics(mk, dk);
  if (with_com) mj_comPos(mk, dk);
  *m = mk;
  return dk;
}

/* ---- the tool wrench from its F/T sensor (controller.tool_wrench), plus bias and noise ---- */
void dag_measure_wrench(dag_ctx* c, int with_noise) {
  const mjData* d = c->d[0]; /* the sensor's reading */
  const mjModel* mk;
  const mjData* dk = controller_kinematics(c, &mk, 0); /* the frames it is turned through */
  const double* mat_s = dk->site_xmat + 9 * c->tool_ft[0];
  const double* p_s = dk->site_xpos + 3 * c->tool_ft[0];
  double force_w[3], moment[3], lever[3], tmp[3];
  /* the sensor's own reading: MuJoCo's, or its low-pass filtered state */
  const double* raw_f = c->ft_alpha[0] > 0 ? c->ft_state : d->sensordata + c->force_adr[0];
  const double* raw_t = c->ft_alpha[0] > 0 ? c->ft_state + 3 : d->sensordata + c->torque_adr[0];
  mju_mulMatVec3(force_w, mat_s, raw_f);
  for (int i = 0; i < 3; i++) force_w[i] += c->weight[i];
  mju_mulMatVec3(moment, mat_s, raw_t);
  const double* com = dk->xipos + 3 * c->tool_body[0];
  for (int i = 0; i < 3; i++) lever[i] = com[i] - p_s[i];
  mju_cross(tmp, lever, c->weight);
  for (int i = 0; i < 3; i++) moment[i] += tmp[i];
  const double* p_ee = dk->site_xpos + 3 * c->tool_ee[0];
  for (int i = 0; i < 3; i++) lever[i] = p_s[i] - p_ee[i];
  mju_cross(tmp, lever, force_w);
  for (int i = 0; i < 3; i++) moment[i] += tmp[i];
  const double* mat_2 = dk->site_xmat + 9 * c->ref_ee[0];
  mju_mulMatTVec3(c->wrench, mat_2, force_w);
  mju_mulMatTVec3(c->wrench + 3, mat_2, moment);
  if (with_noise && c->noise_len[0] > 0) {
    /* a row: noise (6), bias random-walk steps (6), the next command's jitter (1) */
    const double* row = c->noise[0] + DAG_NOISE_COLUMNS * c->noise_i[0];
    for (int i = 0; i < 6; i++) {
      c->ft_bias[i] += row[6 + i];
      c->wrench[i] += row[i];
      c->wrench[i] += c->ft_bias[i];
    }
    c->jitter[0] = (int)row[12];
    c->noise_i[0]++;
  } else if (with_noise && c->bias_on[0]) {
    for (int i = 0; i < 6; i++) c->wrench[i] += c->ft_bias[i];
  }
  if (with_noise && c->tare_n[0] > 0) {
    /* the tare (RobotSide.measure_wrench): less the running average within its window, less
       the window's average after it */
    int taking = c->tare_count[0] < c->tare_n[0];
    if (taking) c->tare_count[0]++;
    for (int i = 0; i < 6; i++) {
      if (taking) c->tare_sum[i] += c->wrench[i];
      c->wrench[i] -= c->tare_sum[i] / c->tare_count[0];
    }
  }
}

/* ---- the relative Jacobian and pose (kinematics.relative_state) ---- */
void dag_relative_state(dag_ctx* c) {
  const mjModel* m;
  const mjData* d = controller_kinematics(c, &m, 1);
  int nv = m->nv;
  double* jw = c->jw[0];
  double* full = c->full[0];
  mj_jacSite(m, d, jw, jw + 3 * nv, c->ref_ee[0]);
  mj_jacSite(m, d, jw + 6 * nv, jw + 9 * nv, c->tool_ee[0]);
  const double* r2 = d->site_xmat + 9 * c->ref_ee[0];
  const double* p2 = d->site_xpos + 3 * c->ref_ee[0];
  const double* p3 = d->site_xpos + 3 * c->tool_ee[0];
  const double* r3 = d->site_xmat + 9 * c->tool_ee[0];
  double dp[3] = {p3[0] - p2[0], p3[1] - p2[1], p3[2] - p2[2]};
  mju_mulMatTVec3(c->p_rel, r2, dp);
  mju_copy3(c->p_2, p2);
  mju_copy(c->r_2, r2, 9);
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      c->r_rel[3 * i + j] = r2[i] * r3[j] + r2[3 + i] * r3[3 + j] + r2[6 + i] * r3[6 + j];
  /* full = blockdiag(R2^T) (J_tool - J_ref) */
  for (int blk = 0; blk < 2; blk++) {
    const double* ja = jw + 3 * blk * nv;       /* reference rows */
    const double* jb = jw + (6 + 3 * blk) * nv; /* tool rows */
    for (int col = 0; col < nv; col++) {
      double v0 = jb[col] - ja[col], v1 = jb[nv + col] - ja[nv + col], v2 = jb[2 * nv + col] - ja[2 * nv + col];
      for (int k = 0; k < 3; k++) full[(3 * blk + k) * nv + col] = r2[k] * v0 + r2[3 + k] * v1 + r2[6 + k] * v2;
    }
  }
  if (c->mode_jr[0] || c->mobile[0]) {
    const double* p = c->p_rel;
    /* S(p) w = p x w */
    if (c->mode_jr[0]) {
      /* -Psi Omega J_A: the reference columns' linear rows lose S(2p3) times their angular rows */
      for (int col = c->ref_col0[0]; col < c->ref_col1[0]; col++) {
        double w[3] = {full[3 * nv + col], full[4 * nv + col], full[5 * nv + col]};
        full[col] -= p[1] * w[2] - p[2] * w[1];
        full[nv + col] -= p[2] * w[0] - p[0] * w[2];
        full[2 * nv + col] -= p[0] * w[1] - p[1] * w[0];
      }
    } else {
      /* without Psi the tool bases' columns are taken back at p2 */
      for (int k = 0; k < c->n_tool_base[0]; k++) {
        int col = c->tool_base_cols[k];
        double w[3] = {full[3 * nv + col], full[4 * nv + col], full[5 * nv + col]};
        full[col] += p[1] * w[2] - p[2] * w[1];
        full[nv + col] += p[2] * w[0] - p[0] * w[2];
        full[2 * nv + col] += p[0] * w[1] - p[1] * w[0];
      }
    }
  }
}

/* ---- eq. (14) (controller.RelativeController.torque), into c->tau; needs dag_relative_state first ---- */
void dag_torque(dag_ctx* c) {
  const mjModel* m = c->m[0];
  mjData* d = c->d[0];
  int nv = m->nv, fa = c->force_axis[0];
  const double* full = c->full[0];
  double* minv_jt = c->minv_jt[0];
  double* chol = c->lam_chol;
  const double* qvel = d->qvel;
  double twist[6];
  for (int r = 0; r < 6; r++) {
    double s = 0.0;
    for (int k = 0; k < nv; k++) s += full[r * nv + k] * qvel[k];
    twist[r] = s;
  }
  mj_solveM(m, d, minv_jt, full, 6);
  for (int i = 0; i < 6; i++)
    for (int j = 0; j < 6; j++) {
      double s = 0.0;
      for (int k = 0; k < nv; k++) s += minv_jt[i * nv + k] * full[j * nv + k];
      chol[6 * i + j] = s;
    }
  mju_cholFactor(chol, 6, 1e-10);

  /* the action's effects (controller.Residual): gain factors and shifts of the target */
  const double* eff = c->effect;
  const double* offset = eff + EFF_POSE_OFFSET;
  double err[6], accel[6], wcmd[6];
  for (int i = 0; i < 3; i++) err[i] = c->t_p_rel[i] + offset[i] - c->p_rel[i];
  rotation_error(err + 3, c->r_rel0, c->r_rel);
  for (int i = 3; i < 6; i++) err[i] += offset[i];
  for (int i = 0; i < 6; i++) {
    double sm = exp2(eff[EFF_LOG2_KP + i]);
    double derr = -twist[i] + (i < 3 ? c->t_v_rel[i] : 0.0);
    accel[i] = c->kp[i] * sm * err[i] + c->kd[i] * sqrt(sm) * exp2(eff[EFF_LOG2_KD + i]) * derr;
  }
  double t_force = c->t_force[0] + eff[EFF_FORCE_OFFSET];
  double f_err = t_force - c->wrench[fa];
  double kf = c->kf[0] * exp2(eff[EFF_LOG2_KF]);
  double kf_i = c->kf_i[0] * exp2(eff[EFF_LOG2_KF_I]);
  double kd_force = c->kd_force[0] * exp2(eff[EFF_LOG2_KD_FORCE]);
  double f_cmd, axis_accel;
  if (c->force_law[0] == FORCE_LAW_ADAPTIVE) {
    adaptive_impedance(c, twist[fa], c->wrench[fa], t_force, exp2(eff[EFF_LOG2_KF]), exp2(eff[EFF_LOG2_KD_FORCE]),
                       exp2(eff[EFF_LOG2_KF_I]), &axis_accel, &f_cmd);
  } else if (c->force_law[0] == FORCE_LAW_INDIRECT) {
    /* the tool's world position along the start normal (RelativeController.indirect_position) */
    double x = 0.0;
    for (int i = 0; i < 3; i++) {
      double p3 = c->p_2[i] + c->r_2[3 * i] * c->p_rel[0] + c->r_2[3 * i + 1] * c->p_rel[1] + c->r_2[3 * i + 2] * c->p_rel[2];
      x += c->t_r_null[3 * i + fa] * p3;
    }
    double v = c->ind_started[0] ? (x - c->ind_xprev[0]) / c->dt[0] : 0.0;
    c->ind_xprev[0] = x;
    indirect_update(c, x, v, c->wrench[fa], t_force, exp2(eff[EFF_LOG2_KF]), exp2(eff[EFF_LOG2_KD_FORCE]),
                    &axis_accel, &f_cmd);
  } else {
    if (kf_i > 0)
      c->integral[0] = clamp(c->integral[0] + kf_i * f_err * c->dt[0], -c->integral_limit[0], c->integral_limit[0]);
    f_cmd = kf * f_err + c->integral[0] + (c->force_feedforward[0] ? t_force : 0.0);
    axis_accel = -kd_force * twist[fa];
  }
  if (c->inertia_shaping[0]) {
    accel[fa] = axis_accel;
    mju_cholSolve(wcmd, chol, accel, 6); /* Lambda_R a */
    wcmd[fa] += f_cmd;
  } else {
    for (int i = 0; i < 6; i++) wcmd[i] = accel[i];
    wcmd[fa] = f_cmd + axis_accel;
  }

  /* null space: hold the reference end-effector's world pose through [J_A 0]^T F_N */
  const double* jref = c->jw[0]; /* (6, nv): the reference site's world Jacobian */
  const double* p2 = d->site_xpos + 3 * c->ref_ee[0];
  const double* r2 = d->site_xmat + 9 * c->ref_ee[0];
  double f_null[6];
  for (int i = 0; i < 3; i++) f_null[i] = c->t_p_null[i] - p2[i];
  rotation_error(f_null + 3, c->t_r_null, r2);
  if (c->null_ki_any[0])
    for (int i = 0; i < 6; i++) {
      c->null_integral[i] += c->null_ki[i] * f_null[i] * c->dt[0];
      f_null[i] += c->null_integral[i];
    }
  for (int i = 0; i < 6; i++) {
    double v = 0.0;
    for (int k = 0; k < nv; k++) v += jref[i * nv + k] * qvel[k];
    f_null[i] = c->null_kp[i] * f_null[i] - c->null_kd[i] * v;
  }
  double* tau0 = c->tau0[0];
  for (int k = 0; k < nv; k++) {
    double s = 0.0;
    for (int i = 0; i < 6; i++) s += jref[i * nv + k] * f_null[i];
    tau0[k] = s;
  }
  for (int i = 0; i < c->n_base[0]; i++) {
    int dof = c->base_dofs[i];
    tau0[dof] += c->base_kp[i] * (c->base_home[i] - d->qpos[c->base_qpos[i]]) - c->base_kd[i] * qvel[dof];
  }
  /* tau = J^T F_R + N tau0, with N tau0 = tau0 - J^T Lambda (J M^-1 tau0) (dynamically consistent),
     or, eq. (14) as printed, N tau0 = tau0 - J^T (J J^T)^-1 J tau0 (static: J_R^+T = (J J^T)^-1 J) */
  double y[6], lam_y[6];
  if (c->null_static[0]) {
    double jjt[36];
    for (int i = 0; i < 6; i++) {
      for (int j = 0; j < 6; j++) {
        double s = 0.0;
        for (int k = 0; k < nv; k++) s += full[i * nv + k] * full[j * nv + k];
        jjt[6 * i + j] = s;
      }
      double s = 0.0;
      for (int k = 0; k < nv; k++) s += full[i * nv + k] * tau0[k];
      y[i] = s;
    }
    mju_cholFactor(jjt, 6, 1e-10);
    mju_cholSolve(lam_y, jjt, y, 6);
  } else {
    for (int i = 0; i < 6; i++) {
      double s = 0.0;
      for (int k = 0; k < nv; k++) s += minv_jt[i * nv + k] * tau0[k];
      y[i] = s;
    }
    mju_cholSolve(lam_y, chol, y, 6);
  }
  for (int i = 0; i < 6; i++) wcmd[i] -= lam_y[i];
  double* tau_full = c->tau_full[0];
  for (int k = 0; k < nv; k++) {
    double s = 0.0;
    for (int i = 0; i < 6; i++) s += full[i * nv + k] * wcmd[i];
    tau_full[k] = s + tau0[k];
  }
  for (int i = 0; i < c->n[0]; i++) c->tau[i] = tau_full[c->dofs[i]];
}

/* ---- the robot side (robot.RobotSide): held user torque plus compensation, every physics step ---- */

/* f_dynamics of the robot's own model minus the true one, at this state (RobotSide._model_bias) */
static void model_bias_error(dag_ctx* c) {
  const mjModel* m2 = c->m_dyn[0];
  mjData* d2 = c->d_dyn[0];
  const mjData* d = c->d[0];
  mju_copy(d2->qpos, d->qpos, m2->nq);
  mju_copy(d2->qvel, d->qvel, m2->nv);
  mj_kinematics(m2, d2);
  mj_comPos(m2, d2);
  mj_comVel(m2, d2);
  double* bias = c->bias_dyn[0];
  mj_rne(m2, d2, 0, bias);
  for (int i = 0; i < c->n[0]; i++) c->bias_err[i] = bias[c->dofs[i]] - d->qfrc_bias[c->dofs[i]];
}

/* the KRC's Cartesian damping per arm at its TCP as a joint-space matrix J^T D J,
   D = diag(2 xi sqrt(k Lambda_ii)) (RobotSide._cartesian_damping_matrices), into c->damp_mat */
static void cartesian_damping_matrices(dag_ctx* c) {
  const mjModel* m = c->m[0];
  mjData* d = c->d[0];
  int nv = m->nv;
  double* mass = c->fullm[0];
  double* jd = c->jd[0];
  mj_fullM(m, d, mass);
  for (int arm = 0; arm < 2; arm++) {
    const int* dofs = c->arm_dofs + DAG_MAXARM * arm;
    int na = c->arm_n[arm];
    int site = c->arm_site[arm];
    mj_jacSite(m, d, jd, jd + 3 * nv, site);
    const double* r = d->site_xmat + 9 * site;
    double jac[6 * DAG_MAXARM], ma[DAG_MAXARM * DAG_MAXARM], x[6 * DAG_MAXARM], lam_inv[36], gain[6];
    for (int blk = 0; blk < 2; blk++)
      for (int row = 0; row < 3; row++)
        for (int j = 0; j < na; j++) {
          double acc = 0.0;
          for (int k = 0; k < 3; k++) acc += r[3 * k + row] * jd[(3 * blk + k) * nv + dofs[j]];
          jac[(3 * blk + row) * na + j] = acc;
        }
    for (int i = 0; i < na; i++)
      for (int j = 0; j < na; j++) ma[na * i + j] = mass[dofs[i] * nv + dofs[j]];
    mju_cholFactor(ma, na, 0.0);
    for (int row = 0; row < 6; row++) mju_cholSolve(x + na * row, ma, jac + na * row, na);
    for (int i = 0; i < 6; i++)
      for (int j = 0; j < 6; j++) {
        double acc = 0.0;
        for (int k = 0; k < na; k++) acc += jac[na * i + k] * x[na * j + k];
        lam_inv[6 * i + j] = acc;
      }
    mju_cholFactor(lam_inv, 6, 0.0);
    for (int i = 0; i < 6; i++) {
      double e[6] = {0, 0, 0, 0, 0, 0}, col[6];
      e[i] = 1.0;
      mju_cholSolve(col, lam_inv, e, 6); /* column i of Lambda */
      gain[i] = 2.0 * c->cart_xi[0] * sqrt(c->cart_k[i] * col[i]);
    }
    double* b = c->damp_mat + DAG_MAXARM * DAG_MAXARM * arm;
    for (int i = 0; i < na; i++)
      for (int j = 0; j < na; j++) {
        double acc = 0.0;
        for (int k = 0; k < 6; k++) acc += jac[na * k + i] * (gain[k] * jac[na * k + j]);
        b[na * i + j] = acc;
      }
  }
}

/* the per-cycle terms of the robot side, at the state the user side measured */
static void robot_cycle_terms(dag_ctx* c) {
  if (c->cart_xi[0] > 0) cartesian_damping_matrices(c);
  if (c->m_dyn[0]) model_bias_error(c);
}

/* the Stribeck drop of the joint friction in motion (robot.RobotSide._stribeck), into extra */
static void stribeck(dag_ctx* c, double* extra) {
  const mjData* d = c->d[0];
  for (int arm = 0; arm < 2; arm++)
    for (int j = 0; j < c->arm_n[arm]; j++) {
      double v = d->qvel[c->arm_dofs[DAG_MAXARM * arm + j]], u = v / c->fric_vs[0];
      double sign = (double)((v > 0) - (v < 0));
      extra[c->arm_cols[DAG_MAXARM * arm + j]] += c->fric_drop[j] * (1.0 - exp(-(u * u))) * sign;
    }
}

/* a new user torque at a control tick (robot.RobotSide.command) */
static void robot_command(dag_ctx* c) {
  int n = c->n[0], delay = c->delay[0];
  robot_cycle_terms(c);
  if (delay == 0) return; /* applied at once: robot_side reads c->tau */
  memcpy(c->tau_next, c->queue, (size_t)n * sizeof(double));
  for (int q = 0; q + 1 < delay; q++) memcpy(c->queue + q * DAG_MAXN, c->queue + (q + 1) * DAG_MAXN, (size_t)n * sizeof(double));
  memcpy(c->queue + (delay - 1) * DAG_MAXN, c->tau, (size_t)n * sizeof(double));
  c->switch_at[0] = c->jitter[0];
}

static void robot_side(dag_ctx* c, int substep) {
  mjData* d = c->d[0];
  int n = c->n[0];
  const double* tau = c->tau;
  if (c->delay[0] > 0) {
    if (substep == c->switch_at[0]) memcpy(c->tau_active, c->tau_next, (size_t)n * sizeof(double));
    tau = c->tau_active;
  }
  if (!(c->m_dyn[0] || c->cart_xi[0] > 0 || c->fric_on[0])) {
    for (int i = 0; i < n; i++) d->ctrl[c->actuators[i]] = tau[i] + d->qfrc_bias[c->dofs[i]];
    return;
  }
  double t[DAG_MAXN];
  for (int i = 0; i < n; i++) t[i] = tau[i] + d->qfrc_bias[c->dofs[i]];
  if (c->m_dyn[0])
    for (int i = 0; i < n; i++) t[i] = t[i] + c->bias_err[i];
  if (c->cart_xi[0] > 0)
    for (int arm = 0; arm < 2; arm++) {
      const double* b = c->damp_mat + DAG_MAXARM * DAG_MAXARM * arm;
      int na = c->arm_n[arm];
      for (int i = 0; i < na; i++) {
        double acc = 0.0;
        for (int j = 0; j < na; j++) acc += b[na * i + j] * d->qvel[c->arm_dofs[DAG_MAXARM * arm + j]];
        int col = c->arm_cols[DAG_MAXARM * arm + i];
        t[col] = t[col] - acc;
      }
    }
  if (c->fric_on[0]) {
    double extra[DAG_MAXN];
    for (int i = 0; i < n; i++) extra[i] = 0.0;
    stribeck(c, extra);
    for (int i = 0; i < n; i++) t[i] = t[i] + extra[i];
  }
  for (int i = 0; i < n; i++) d->ctrl[c->actuators[i]] = t[i];
}

/* after a physics step: the F/T sensor's low-pass filter takes in MuJoCo's reading (RobotSide.sense) */
static void sense(dag_ctx* c) {
  if (c->ft_alpha[0] <= 0) return;
  const double* sd = c->d[0]->sensordata;
  double a = c->ft_alpha[0];
  for (int i = 0; i < 3; i++) {
    c->ft_state[i] = c->ft_state[i] + a * (sd[c->force_adr[0] + i] - c->ft_state[i]);
    c->ft_state[3 + i] = c->ft_state[3 + i] + a * (sd[c->torque_adr[0] + i] - c->ft_state[3 + i]);
  }
}

/* ---- the observation at a fresh state (DualArmEnv._observation_numpy); needs dag_relative_state.
 * Each entry is written at the offset layout.py gave it (c->obs_off[OBS_<NAME>]). ---- */
static void observe(dag_ctx* c) {
  const mjData* d = c->d[0];
  int n = c->n[0], nv = c->m[0]->nv, no = c->n_obs[0];
  double* b = c->obs64;
  const int* off = c->obs_off;
  const double* full = c->full[0];
  double* e = b + off[OBS_REL_POS_ERROR];
  for (int i = 0; i < 3; i++) e[i] = c->t_p_rel[i] - c->p_rel[i];
  rotation_error(b + off[OBS_REL_ROT_ERROR], c->r_rel0, c->r_rel);
  e = b + off[OBS_REL_TWIST];
  for (int r = 0; r < 6; r++) {
    double s = 0.0;
    for (int k = 0; k < n; k++) s += full[r * nv + c->dofs[k]] * d->qvel[c->dofs[k]];
    e[r] = s;
  }
  for (int i = 0; i < 6; i++) b[off[OBS_WRENCH] + i] = c->wrench[i];
  b[off[OBS_DESIRED_FORCE]] = c->t_force[0];
  b[off[OBS_PHASE]] = c->t_phase[0];
  b[off[OBS_PHASE] + 1] = c->t_phase[1];
  b[off[OBS_EPISODE_FRACTION]] = (double)c->step_count[0] / c->max_steps[0];
  for (int k = 0; k < n; k++) {
    b[off[OBS_JOINT_POS] + k] = d->qpos[c->qpos_idx[k]];
    b[off[OBS_JOINT_VEL] + k] = d->qvel[c->dofs[k]];
  }
  for (int i = 0; i < no; i++) {
    double v = b[i];
    if (isnan(v)) v = 0.0;
    c->obs[i] = (float)clamp(v, c->obs_low[i], c->obs_high[i]);
  }
}

/* total force [N, world] of the stylus tip on the task's surfaces (tasks.Task.contact_force) */
static void contact_force(dag_ctx* c, double total[3]) {
  const mjModel* m = c->m[0];
  const mjData* d = c->d[0];
  double buf[6], f[3];
  total[0] = total[1] = total[2] = 0.0;
  for (int i = 0; i < d->ncon; i++) {
    const mjContact* con = d->contact + i;
    int g1 = con->geom[0], g2 = con->geom[1], tool = c->tool_geom[0];
    int s1 = 0, s2 = 0;
    for (int k = 0; k < c->n_surface[0]; k++) {
      s1 |= g1 == c->surface_geoms[k];
      s2 |= g2 == c->surface_geoms[k];
    }
    double sign;
    if (g1 == tool && s2)
      sign = 1.0;
    else if (g2 == tool && s1)
      sign = -1.0;
    else
      continue;
    mj_contactForce(m, d, i, buf);
    mju_mulMatTVec3(f, con->frame, buf);
    for (int k = 0; k < 3; k++) total[k] += sign * f[k];
  }
}

/* the stylus's normal contact force along y_R, in the current reference frame */
static double contact_normal(dag_ctx* c) {
  double total[3];
  contact_force(c, total);
  const double* r2 = c->d[0]->site_xmat + 9 * c->ref_ee[0];
  int fa = c->force_axis[0];
  return r2[fa] * total[0] + r2[3 + fa] * total[1] + r2[6 + fa] * total[2];
}

/* whether the task's success site lies in its box, in the frame site's coordinates, at the current
   (physics) state (tasks.Success.reached); 0 where the task has no success */
static double succeeded(const dag_ctx* c) {
  if (c->success_site[0] < 0) return 0.0;
  const mjData* d = c->d[0];
  const double* ps = d->site_xpos + 3 * c->success_site[0];
  const double* pf = d->site_xpos + 3 * c->success_frame[0];
  double dp[3] = {ps[0] - pf[0], ps[1] - pf[1], ps[2] - pf[2]}, local[3];
  mju_mulMatTVec3(local, d->site_xmat + 9 * c->success_frame[0], dp);
  for (int k = 0; k < 3; k++)
    if (!(local[k] >= c->success_low[k] && local[k] <= c->success_high[k])) return 0.0;
  return 1.0;
}

/* reward terms (tasks.Task.reward) and info values into c->out; the window, the force unit and
   cap, and the contact-loss ending are the objective's (tasks.Objective) */
static void score(dag_ctx* c, const double* action, double normal) {
  double* out = c->out;
  int fa = c->force_axis[0];
  const double* e = c->obs64 + c->obs_off[OBS_REL_POS_ERROR];
  double f_err = c->t_force[0] - (c->reward_contact[0] ? normal : c->wrench[fa]);
  double motion_err = hypot(e[0], e[2]);
  double aa = 0.0;
  for (int i = 0; i < c->n_action[0]; i++) aa += action[i] * action[i];
  double ef = f_err / c->force_unit[0], em = motion_err / c->motion_scale[0];
  int scored = c->step_count[0] * c->dt[0] > c->reward_after[0];
  out[OUT_REWARD_FORCE] = scored ? -c->reward_weights[W_FORCE] * fmin(ef * ef, c->force_cap[0]) : 0.0;
  out[OUT_REWARD_MOTION] = scored ? -c->reward_weights[W_MOTION] * fmin(em * em, 4.0) : 0.0;
  out[OUT_REWARD_ACTION] = -c->reward_weights[W_ACTION] * aa;
  out[OUT_REWARD_TIME] = -c->reward_weights[W_TIME];
  double excess = fmax(0.0, -normal - c->force_limit[0]) / c->force_unit[0];
  out[OUT_REWARD_OVERFORCE] = -c->reward_weights[W_OVERFORCE] * excess * excess;
  out[OUT_REWARD_END] = 0.0;
  out[OUT_CONTACT_LOST] = 0.0;
  if (c->loss_steps[0] > 0 && scored) {
    c->loss_count[0] = normal < DAG_IN_CONTACT_FORCE ? 0 : c->loss_count[0] + 1;
    if (c->loss_count[0] >= c->loss_steps[0]) {
      out[OUT_CONTACT_LOST] = 1.0;
      out[OUT_REWARD_END] = c->end_penalty[0] * (c->max_steps[0] - c->step_count[0]);
    }
  }
  out[OUT_SUCCESS] = succeeded(c);
  if (out[OUT_SUCCESS] != 0.0) { /* reached: the episode ends well, whatever else this step did */
    out[OUT_CONTACT_LOST] = 0.0;
    out[OUT_REWARD_END] = 0.0;
  }
  out[OUT_REWARD] = out[OUT_REWARD_FORCE] + out[OUT_REWARD_MOTION] + out[OUT_REWARD_ACTION] +
                    out[OUT_REWARD_TIME] + out[OUT_REWARD_OVERFORCE] + out[OUT_REWARD_END];
  out[OUT_NORMAL_FORCE] = c->wrench[fa];
  out[OUT_DESIRED_FORCE] = c->t_force[0];
  out[OUT_CONTACT_NORMAL_FORCE] = normal;
  for (int i = 0; i < 3; i++) out[OUT_REL_POS_ERROR + i] = e[i];
}

/* After reset: target at t = 0, wrench and observation at the (fresh) start state. */
void dag_reset(dag_ctx* c) {
  c->integral[0] = 0.0;
  indirect_reset(c);
  c->aim_phi[0] = 0.0;
  for (int i = 0; i < 6; i++) c->null_integral[i] = 0.0;
  c->step_count[0] = 0;
  c->loss_count[0] = 0;
  c->fresh[0] = 1;
  /* the robot side forgets its commands; the F/T filter starts settled on the current reading */
  memset(c->tau_active, 0, sizeof(c->tau_active));
  memset(c->tau_next, 0, sizeof(c->tau_next));
  memset(c->queue, 0, sizeof(c->queue));
  memcpy(c->ft_bias, c->ft_bias0, sizeof(c->ft_bias)); /* zero unless a condition drew one */
  c->switch_at[0] = 0;
  c->jitter[0] = 0;
  c->tare_count[0] = 0;
  memset(c->tare_sum, 0, sizeof(c->tare_sum));
  const double* sd = c->d[0]->sensordata;
  for (int i = 0; i < 3; i++) {
    c->ft_state[i] = sd[c->force_adr[0] + i];
    c->ft_state[3 + i] = sd[c->torque_adr[0] + i];
  }
  robot_cycle_terms(c); /* at the start state, as RobotSide.reset */
  dag_target(c, 0);
  dag_measure_wrench(c, 1);
  dag_relative_state(c);
  observe(c);
}

/* One environment step (DualArmEnv.step after its argument checks). */
int dag_step(dag_ctx* c) {
  const mjModel* m = c->m[0];
  mjData* d = c->d[0];
  double action[DAG_MAXACTION];
  int na = c->n_action[0];
  for (int i = 0; i < na; i++) {
    if (!isfinite(c->action[i])) return DAG_BAD_ACTION;
    action[i] = fmin(fmax(c->action[i], -1.0), 1.0); /* the Box convention: clip */
  }
  /* one reading per step (two after a diverged step without reset) */
  int readings = c->fresh[0] ? 1 : 2;
  if (c->noise_len[0] > 0 && c->noise_i[0] + readings > c->noise_len[0]) return DAG_NEED_NOISE;
  for (int r = 0; r < DAG_NEFFECT; r++) {
    const double* row = c->action_map + r * DAG_MAXACTION;
    double s = 0.0;
    for (int i = 0; i < na; i++) s += row[i] * action[i];
    c->effect[r] = s;
  }

  dag_target(c, c->step_count[0]);
  int diverged = 0;
  for (int k = 0; k < c->n_substeps[0]; k++) {
    if (k > 0 || !c->fresh[0]) mj_step1(m, d);
    if (k == 0) {
      if (!c->fresh[0]) dag_measure_wrench(c, 1);
      dag_relative_state(c);
      dag_torque(c);
      double s = 0.0;
      for (int i = 0; i < c->n[0]; i++) s += c->tau[i];
      if (!isfinite(s)) {
        diverged = 1;
        break;
      }
      robot_command(c);
    }
    robot_side(c, k);
    mj_step2(m, d);
    sense(c);
  }
  c->step_count[0]++;
  c->fresh[0] = 0;
  if (!diverged) {
    /* a NaN fails the comparison too */
    for (int i = 0; i < m->nv; i++)
      if (!(fabs(d->qvel[i]) < c->max_joint_speed[0])) diverged = 1;
    double qsum = 0.0;
    for (int i = 0; i < m->nq; i++) qsum += d->qpos[i];
    if (!isfinite(qsum)) diverged = 1;
  }
  if (diverged) {
    memset(c->out, 0, sizeof(c->out));
    c->out[OUT_DESIRED_FORCE] = c->t_force[0];
    return DAG_DIVERGED;
  }
  /* the last physics step's contact force, while efc_force is current (mj_step1 rebuilds the
     contacts), at the F/T sensor's instant */
  double normal = contact_normal(c);
  /* position and velocity stages of the new state: observed now, reused by the next step */
  mj_step1(m, d);
  c->fresh[0] = 1;
  dag_measure_wrench(c, 1);
  dag_target(c, c->step_count[0]);
  dag_relative_state(c);
  observe(c);
  score(c, action, normal);
  return DAG_OK;
}

/* Nothing: the cost of one call from Python, for the benchmark's breakdown. */
void dag_noop(dag_ctx* c) { (void)c; }

/* ---- batched steps over native threads (dualarm_gym.envs.vector) ----
 * Many environments' dag_step in one call from Python, spread over threads; the GIL is released
 * for the whole call (ctypes). Each context owns its mjModel and mjData, so the steps share nothing
 * but read-only code. Contexts whose pointer is NULL are skipped (their rows are left as they are).
 * The actions come in as one (n, DAG_MAXACTION) block and the observations and step outputs go out
 * into (n, obs_stride) and (n, DAG_NOUT) blocks, so Python touches no context per step.
 * Two ways to run it, both measured by benchmarks/batch.py: threads made for each call
 * (dag_step_batch), or a persistent pool whose workers sleep between calls (dag_pool_step). */
#include <pthread.h>
#include <stdatomic.h>

typedef struct {
  dag_ctx* const* ctxs;
  int n;
  const double* actions; /* (n, DAG_MAXACTION) */
  float* obs;            /* (n, obs_stride) */
  int obs_stride;
  double* out;           /* (n, DAG_NOUT) */
  int* status;           /* (n) */
  atomic_int next;       /* the next environment to take: threads take them one at a time */
} dag_batch;

static void batch_work(dag_batch* b) {
  for (;;) {
    int i = atomic_fetch_add(&b->next, 1);
    if (i >= b->n) return;
    dag_ctx* c = b->ctxs[i];
    if (c == NULL) continue;
    memcpy(c->action, b->actions + (size_t)i * DAG_MAXACTION, sizeof(c->action));
    b->status[i] = dag_step(c);
    memcpy(b->obs + (size_t)i * b->obs_stride, c->obs, (size_t)b->obs_stride * sizeof(float));
    memcpy(b->out + (size_t)i * DAG_NOUT, c->out, sizeof(c->out));
  }
}

static void batch_init(dag_batch* b, dag_ctx* const* ctxs, int n, const double* actions, float* obs,
                       int obs_stride, double* out, int* status) {
  b->ctxs = ctxs;
  b->n = n;
  b->actions = actions;
  b->obs = obs;
  b->obs_stride = obs_stride;
  b->out = out;
  b->status = status;
  atomic_init(&b->next, 0);
}

static void* batch_thread(void* arg) {
  batch_work((dag_batch*)arg);
  return NULL;
}

/* Steps ctxs[0..n) on n_threads threads (the caller's among them), made for this call.
 * Returns 0, or -1 if no thread could be made (then every step ran on the caller's thread). */
int dag_step_batch(dag_ctx* const* ctxs, int n, const double* actions, float* obs, int obs_stride,
                   double* out, int* status, int n_threads) {
  dag_batch b;
  batch_init(&b, ctxs, n, actions, obs, obs_stride, out, status);
  pthread_t threads[64];
  int made = 0, failed = 0;
  if (n_threads > 64) n_threads = 64;
  for (int t = 1; t < n_threads && t < n; t++) {
    if (pthread_create(&threads[made], NULL, batch_thread, &b) == 0)
      made++;
    else
      failed = 1;
  }
  batch_work(&b);
  for (int t = 0; t < made; t++) pthread_join(threads[t], NULL);
  return failed && made == 0 && n_threads > 1 ? -1 : 0;
}

/* A persistent pool: n_threads - 1 workers, and the caller's thread works too. Between calls a
 * worker spins for up to spin_us microseconds (a training loop's next step usually comes sooner),
 * then sleeps on a condition variable; the caller spins until the workers are done. Waking a
 * sleeping thread costs tens of microseconds on a virtual machine, at both ends of every call:
 * that is what the spinning saves. One call at a time per pool. */
#include <time.h>

static void cpu_relax(void) {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  __asm__ __volatile__("yield");
#endif
}

static double now_us(void) {
  struct timespec ts;
  timespec_get(&ts, TIME_UTC);
  return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

typedef struct {
  int n_workers;
  double spin_us;
  pthread_t* threads;
  pthread_mutex_t mu;
  pthread_cond_t start; /* a new generation of work, or stop */
  int sleepers;         /* workers waiting on `start` (under mu) */
  atomic_long generation;
  atomic_int busy; /* workers still in this generation */
  atomic_int stop;
  dag_batch* job; /* published before `generation` moves on */
} dag_pool;

/* Wait until the generation moves past `seen` (returns it) or the pool stops (returns -1). */
static long pool_wait(dag_pool* p, long seen) {
  double until = p->spin_us > 0 ? now_us() + p->spin_us : 0.0;
  for (int k = 0; p->spin_us > 0; k++) {
    long g = atomic_load_explicit(&p->generation, memory_order_acquire);
    if (atomic_load(&p->stop)) return -1;
    if (g != seen) return g;
    cpu_relax();
    if ((k & 63) == 63 && now_us() > until) break;
  }
  pthread_mutex_lock(&p->mu);
  p->sleepers++;
  long g;
  while ((g = atomic_load(&p->generation)) == seen && !atomic_load(&p->stop)) pthread_cond_wait(&p->start, &p->mu);
  p->sleepers--;
  pthread_mutex_unlock(&p->mu);
  return atomic_load(&p->stop) ? -1 : g;
}

static void* pool_worker(void* arg) {
  dag_pool* p = (dag_pool*)arg;
  long seen = 0;
  for (;;) {
    seen = pool_wait(p, seen);
    if (seen < 0) return NULL;
    batch_work(p->job);
    atomic_fetch_sub_explicit(&p->busy, 1, memory_order_release);
  }
}

void dag_pool_free(dag_pool* p);

/* A pool for n_threads threads in all (the caller's included); NULL if it cannot be made. */
dag_pool* dag_pool_new(int n_threads, double spin_us) {
  dag_pool* p = calloc(1, sizeof(dag_pool));
  if (p == NULL) return NULL;
  int n_workers = n_threads > 1 ? n_threads - 1 : 0;
  p->spin_us = spin_us;
  atomic_init(&p->generation, 0);
  atomic_init(&p->busy, 0);
  atomic_init(&p->stop, 0);
  p->threads = calloc((size_t)(n_workers > 0 ? n_workers : 1), sizeof(pthread_t));
  if (p->threads == NULL || pthread_mutex_init(&p->mu, NULL) != 0) {
    free(p->threads);
    free(p);
    return NULL;
  }
  pthread_cond_init(&p->start, NULL);
  for (int t = 0; t < n_workers; t++) {
    if (pthread_create(&p->threads[t], NULL, pool_worker, p) != 0) {
      dag_pool_free(p);
      return NULL;
    }
    p->n_workers++;
  }
  return p;
}

int dag_pool_threads(const dag_pool* p) { return p->n_workers + 1; }

/* Steps ctxs[0..n) on the pool's threads; as dag_step_batch. */
int dag_pool_step(dag_pool* p, dag_ctx* const* ctxs, int n, const double* actions, float* obs,
                  int obs_stride, double* out, int* status) {
  dag_batch b;
  batch_init(&b, ctxs, n, actions, obs, obs_stride, out, status);
  int wake = p->n_workers > 0 && n > 1; /* a worker that finds nothing left returns at once */
  if (wake) {
    p->job = &b;
    atomic_store(&p->busy, p->n_workers);
    pthread_mutex_lock(&p->mu);
    atomic_fetch_add_explicit(&p->generation, 1, memory_order_release);
    if (p->sleepers > 0) pthread_cond_broadcast(&p->start);
    pthread_mutex_unlock(&p->mu);
  }
  batch_work(&b);
  if (wake) {
    while (atomic_load_explicit(&p->busy, memory_order_acquire) > 0) cpu_relax();
    p->job = NULL;
  }
  return 0;
}

void dag_pool_free(dag_pool* p) {
  if (p == NULL) return;
  pthread_mutex_lock(&p->mu);
  atomic_store(&p->stop, 1);
  pthread_cond_broadcast(&p->start);
  pthread_mutex_unlock(&p->mu);
  for (int t = 0; t < p->n_workers; t++) pthread_join(p->threads[t], NULL);
  pthread_cond_destroy(&p->start);
  pthread_mutex_destroy(&p->mu);
  free(p->threads);
  free(p);
}
