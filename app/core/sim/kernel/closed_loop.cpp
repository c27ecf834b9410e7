// The closed loop of tsmc-lab in C++: plant, nominal model, control laws, actuators, RK4 steps
// and the accurate integrator. Called from Python through a C ABI (ctypes): see compiled.py,
// which builds this file into a per-user cache (build.py) and says what each argument holds.
//
// Every formula here is written once and is the same, operation for operation, as the Python
// kernel (python.py, the fallback and the test oracle) and the laws of app/core/control/laws.py,
// so that both kernels give the same floats: no -ffast-math, no FMA contraction
// (-ffp-contract=off), the same evaluation order, std::pow / std::copysign / std::tanh /
// std::sin from the same libm as CPython's float operations and math module.
//
// Units: rad, rad/s, rad/s², N·m, s.

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <cstdio>
#include <new>
#include <string>

namespace tsmc {

// ---- the arm models ----------------------------------------------------------------------------
// The arms of tsmc-lab have revolute joints only, so the models use a joint collection of the four
// revolute kinds Pinocchio's URDF parser makes (and the mimic joint its model code refers to): the
// same joint code as Pinocchio's default collection, about a third of its compile time.
template<typename _Scalar, int _Options>
struct RevoluteJoints
{
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
  typedef pinocchio::JointModelRevoluteUnalignedTpl<Scalar, Options> JointModelRevoluteUnaligned;
  typedef pinocchio::JointModelMimicTpl<Scalar, Options, RevoluteJoints> JointModelMimic;
  typedef boost::variant<JointModelRX, JointModelRY, JointModelRZ, JointModelRevoluteUnaligned,
                         boost::recursive_wrapper<JointModelMimic>>
    JointModelVariant;
  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 0> JointDataRX;
  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 1> JointDataRY;
  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 2> JointDataRZ;
  typedef pinocchio::JointDataRevoluteUnalignedTpl<Scalar, Options> JointDataRevoluteUnaligned;
  typedef pinocchio::JointDataMimicTpl<Scalar, Options, RevoluteJoints> JointDataMimic;
  typedef boost::variant<JointDataRX, JointDataRY, JointDataRZ, JointDataRevoluteUnaligned,
                         boost::recursive_wrapper<JointDataMimic>>
    JointDataVariant;
};

typedef pinocchio::ModelTpl<double, 0, RevoluteJoints> Model;
typedef pinocchio::DataTpl<double, 0, RevoluteJoints> Data;
typedef Eigen::VectorXd Vec;

constexpr int MAXJ = 16;  // joints at most (the arms have 2 to 7)

// One Pinocchio model with its data: the controller's nominal model or the plant.
// ``load_*``: eq. (17)'s state-dependent load (body mass m(q) = m + a·max(0, sin q_i), its
// centre of mass and rotational inertia fixed), set before every evaluation of the plant
// (app/core/model/dynamics.py, VaryingMass). load_joint < 0: none.
struct Arm
{
  Model model;
  Data data;
  int load_joint = -1, load_index = 0;
  double load_mass = 0.0, load_amplitude = 0.0;

  explicit Arm(const Model & m) : model(m), data(m) {}

  void at(const double * q)
  {
    if (load_joint >= 0)
      model.inertias[load_joint].mass() =
        load_mass + load_amplitude * std::max(0.0, std::sin(q[load_index]));
  }
};

// ---- the control laws (app/core/control/laws.py, each written there once for Python) -----------
enum LawKind { TSM = 0, TSM_SWITCHING = 1, SMC = 2, CTC = 3, STA = 4 };
enum Switching { SIGN = 0, SAT = 1 };

struct Law
{
  int kind, switching;
  double gamma, g2, rho, inv_boundary;
  double eps2;  // > 0: the regularised powers of the accurate integrator, sig_ε(x)^p
  double b[MAXJ], c[MAXJ], k1[MAXJ], k2[MAXJ], lam[MAXJ], kp[MAXJ], kd[MAXJ];
  double sta_alpha[MAXJ], sta_beta[MAXJ];  // the super-twisting α, β (``rho`` is its ½)

  // a law with an integrator state z per joint (the STA): ż = g of eval
  bool stateful() const { return kind == STA; }

  // sig(x)^p = |x|^p·sign(x); regularised: x·(x² + ε²)^((p−1)/2) (laws.soft_sig)
  double sig(double x, double p) const
  {
    if (eps2 > 0.0)
      return x * std::pow(x * x + eps2, (p - 1.0) * 0.5);
    return std::copysign(std::pow(std::fabs(x), p), x);
  }

  // w(σ) of eq. (10)/(11) and of SMC: sign (regularised: its p = 0 power) or sat(σ/Δ)
  double w(double s) const
  {
    if (switching == SIGN)
      return eps2 > 0.0 ? sig(s, 0.0) : (double)((s > 0.0) - (s < 0.0));
    const double x = s * inv_boundary;
    return (-1.0 <= x && x <= 1.0) ? x : (double)((x > 0.0) - (x < 0.0));
  }

  // d/dx of the regularised sig_ε(x)^p: (x² + ε²)^((p−3)/2)·(p·x² + ε²) (the accurate integrator's
  // Jacobian; only with eps2 > 0, where it is finite)
  double dsig(double x, double p) const
  {
    const double r = x * x + eps2;
    return std::pow(r, (p - 3.0) * 0.5) * (p * x * x + eps2);
  }

  // dw/dσ of the switching function
  double dw(double s) const
  {
    if (switching == SIGN)
      return dsig(s, 0.0);
    const double x = s * inv_boundary;
    return (-1.0 <= x && x <= 1.0) ? inv_boundary : 0.0;
  }

  // ∂a/∂e and ∂a/∂ė of joint j (regularised powers), the derivatives of eval's formulas
  void slopes(int j, double e, double d, double & da_de, double & da_dd) const
  {
    switch (kind)
    {
    case TSM:
    case TSM_SWITCHING:
    {
      const double s = e + b[j] * sig(d, gamma);
      const double da_ds = -k1[j] - k2[j] * (kind == TSM ? dsig(s, rho) : dw(s));
      da_de = da_ds;
      da_dd = da_ds * b[j] * dsig(d, gamma) - c[j] * dsig(d, 2.0 - gamma);
      return;
    }
    case SMC:
    {
      const double s = d + lam[j] * e;
      const double da_ds = -k1[j] - k2[j] * dw(s);
      da_de = da_ds * lam[j];
      da_dd = -lam[j] + da_ds;
      return;
    }
    case STA:  // a's part in (e, ė) at a fixed z (∂a/∂z and ż's slopes: Loop::jacobian)
    {
      const double s = d + lam[j] * e;
      const double da_ds = -sta_alpha[j] * dsig(s, rho);
      da_de = da_ds * lam[j];
      da_dd = -lam[j] + da_ds;
      return;
    }
    default:
      da_de = -kp[j];
      da_dd = -kd[j];
    }
  }

  // a_cmd (rad/s²) and σ of joint j for e, ė, q̈_d, at the integrator z = 0 of a stateful law
  void eval(int j, double e, double d, double A, double & a, double & s) const
  {
    double g;
    eval(j, e, d, A, 0.0, a, s, g);
  }

  // a_cmd (rad/s²), σ and a stateful law's ż = g (rad/s³; untouched by the others) of joint j for
  // e, ė, q̈_d and the law's integrator z (rad/s²)
  void eval(int j, double e, double d, double A, double z, double & a, double & s, double & g) const
  {
    switch (kind)
    {
    case STA:  // super-twisting on s = ė + λe: a = q̈d − λė − α·sig(s)^½ + z, ż = −β·sign(s)
      s = d + lam[j] * e;
      a = A - lam[j] * d - sta_alpha[j] * sig(s, rho) + z;
      g = -sta_beta[j] * w(s);
      return;
    case TSM:  // (8), (12)-(13) corrected: a = q̈d − k1σ − k2·sig(σ)^ρ − c·sig(ė)^(2−γ), c = 1/(bγ)
      s = e + b[j] * sig(d, gamma);
      a = A - k1[j] * s - k2[j] * sig(s, rho) - c[j] * sig(d, g2);
      return;
    case TSM_SWITCHING:  // (8), (10)-(11) corrected: a = q̈d − k1σ − k2·w(σ) − c·sig(ė)^(2−γ)
      s = e + b[j] * sig(d, gamma);
      a = A - k1[j] * s - k2[j] * w(s) - c[j] * sig(d, 2.0 - gamma);
      return;
    case SMC:  // s = ė + λe; a = q̈d − λė − k1·s − k2·w(s)
      s = d + lam[j] * e;
      a = A - lam[j] * d - k1[j] * s - k2[j] * w(s);
      return;
    default:  // computed torque: a = q̈d − kd·ė − kp·e; "σ" = ė + (kp/kd)·e
      a = A - kd[j] * d - kp[j] * e;
      s = d + (kp[j] / kd[j]) * e;
    }
  }
};

// ---- the actuators (app/core/model/actuators.py) -------------------------------------------------
struct Actuators
{
  int saturate, friction;
  double limit[MAXJ];
  double viscous[MAXJ], coulomb_pos[MAXJ], coulomb_neg[MAXJ], inv_smooth;

  // τ_act = clip(τ_cmd, −L, L)
  double saturated(double t, int j) const
  {
    return saturate ? std::min(std::max(t, -limit[j]), limit[j]) : t;
  }

  // τ_net = τ_act + w − f(q̇), f = B·q̇ + tanh(q̇/v_s)·(Tc⁺ if q̇ ≥ 0 else |Tc⁻|)
  double net(double t, double w, double v, int j) const
  {
    if (!friction)
      return t + w;
    return t + w - (viscous[j] * v + std::tanh(v * inv_smooth) * (v >= 0.0 ? coulomb_pos[j] : coulomb_neg[j]));
  }
};

// The reference q_d(t) = c0 + c1·e^(−r1 t) + c2·e^(−r2 t) (eq. 16/18; app/core/model/trajectory.py),
// for the accurate integrator, which evaluates it between grid points.
struct Reference
{
  double c0[MAXJ], c1[MAXJ], c2[MAXJ], r1, r2;

  void at(double t, int n, double * qd, double * vd, double * ad) const
  {
    for (int j = 0; j < n; ++j)
    {
      const double e1 = c1[j] * std::exp(-r1 * t), e2 = c2[j] * std::exp(-r2 * t);
      qd[j] = c0[j] + e1 + e2;
      vd[j] = -r1 * e1 - r2 * e2;
      ad[j] = r1 * r1 * e1 + r2 * r2 * e2;
    }
  }

  // d³q_d/dt³ (the accurate integrator's ∂f/∂t)
  void jerk(double t, int n, double * jd) const
  {
    for (int j = 0; j < n; ++j)
      jd[j] = -r1 * r1 * r1 * c1[j] * std::exp(-r1 * t) - r2 * r2 * r2 * c2[j] * std::exp(-r2 * t);
  }
};

// ---- one run's closed loop ------------------------------------------------------------------------
enum Measured { TRUE_STATE = 0, EXACT_VELOCITY = 1, FILTERED_VELOCITY = 2 };

struct Loop
{
  int n, sampled, measured;
  double h, h2, h6;
  double al, bl;  // the velocity filter: v̂ = al·v̂ + bl·(z − z_prev)
  Arm * nominal;
  Arm * plant;
  Law law;
  Actuators act;
  Reference ref;
  Vec qa, va, aa, ta;  // Pinocchio's inputs

  Loop(int n_, Arm * nom, Arm * pl) : n(n_), nominal(nom), plant(pl), qa(n_), va(n_), aa(n_), ta(n_) {}

  // τ_cmd after saturation, from the controller's view (q, q̇) and a_cmd: RNEA on the nominal model
  void torque(const double * q, const double * v, const double * a, double * t)
  {
    for (int j = 0; j < n; ++j)
    {
      qa[j] = q[j];
      va[j] = v[j];
      aa[j] = a[j];
    }
    pinocchio::rnea(nominal->model, nominal->data, qa, va, aa);
    for (int j = 0; j < n; ++j)
      t[j] = act.saturated(nominal->data.tau[j], j);
  }

  // q̈ of the plant at (q, q̇) under τ_net (already in ``ta``): ABA, after eq. (17)'s load
  void forward(const double * q, const double * v, double * acc)
  {
    for (int j = 0; j < n; ++j)
    {
      qa[j] = q[j];
      va[j] = v[j];
    }
    plant->at(q);
    pinocchio::aba(plant->model, plant->data, qa, va, ta);
    for (int j = 0; j < n; ++j)
      acc[j] = plant->data.ddq[j];
  }

  // One RK4 stage at (q, q̇): with the law (continuous control) τ at this stage from the
  // reference row (rq, rv, ra); else the held τ, whose τ_net changes with q̇ only through friction.
  // A stateful law reads its integrator at this stage, z, and leaves its rate in g (continuous control).
  void stage(const double * q, const double * v, const double * z, const double * rq, const double * rv, const double * ra,
             const double * w, double * t, double * s, double * g, double * acc)
  {
    if (!sampled)
    {
      double a[MAXJ];
      for (int j = 0; j < n; ++j)
        law.eval(j, q[j] - rq[j], v[j] - rv[j], ra[j], z[j], a[j], s[j], g[j]);
      torque(q, v, a, t);
      for (int j = 0; j < n; ++j)
        ta[j] = act.net(t[j], w[j], v[j], j);
    }
    else if (act.friction)
    {
      for (int j = 0; j < n; ++j)
        ta[j] = act.net(t[j], w[j], v[j], j);
    }
    forward(q, v, acc);
  }

  // ``steps`` RK4 steps from step index k0 (python.py's ``run``, operation for operation): x =
  // (q, q̇) and tau (the held τ_cmd) in/out, est = (z_prev, v̂) in/out, zs = a stateful law's
  // integrator in/out (continuous: along the RK4 stages; sampled: z += T_s·ż at each sample, after
  // its torque; see app/core/sim/kernel/__init__.py); ref/mid: rows (q_d, q̇_d, q̈_d)
  // at t_k (steps + 1 rows each) and t_k + h/2 (steps rows); noise row of step k:
  // noise[floor(k / spn + 1e-9)]; records one row per step into Q, V, S, T, W. Returns 0, or
  // 1 when a noise or measurement row is out of range.
  int run(long k0, long steps, double * x, double * tau, double * est, const double * ref_q, const double * ref_v,
          const double * ref_a, const double * mid_q, const double * mid_v, const double * mid_a, const double * noise,
          long noise_rows, double spn, long hold, const double * mrows, long mrows_count, double * Q, double * V,
          double * S, double * T, double * W, double * zs)
  {
    double y[MAXJ], p[MAXJ], u[MAXJ], pp[MAXJ], uu[MAXJ], ppp[MAXJ], uuu[MAXJ];
    double acc1[MAXJ], acc2[MAXJ], acc3[MAXJ], acc4[MAXJ], s[MAXJ], t[MAXJ], zp[MAXJ], vh[MAXJ];
    double z[MAXJ], z2[MAXJ], z3[MAXJ], z4[MAXJ], g[MAXJ], g1[MAXJ], g2[MAXJ], g3[MAXJ], g4[MAXJ];
    const bool stateful = law.stateful(), rk_z = stateful && !sampled;
    const double hs = hold * h;  // the sample period T_s
    double * q = x;
    for (int j = 0; j < n; ++j)
    {
      z[j] = stateful ? zs[j] : 0.0;
      z2[j] = z3[j] = z4[j] = g[j] = g1[j] = g2[j] = g3[j] = g4[j] = 0.0;
      y[j] = x[n + j];
      t[j] = tau[j];
      s[j] = 0.0;
      zp[j] = est[j];
      vh[j] = est[n + j];
    }
    for (long i = 0; i < steps; ++i)
    {
      const long k = k0 + i;
      const long row = (long)((double)k / spn + 1e-9);  // app.core.model.noise.step_sample
      if (row < 0 || row >= noise_rows)
        return 1;
      const double * w = noise + row * n;
      const double *Pq = ref_q + i * n, *Pv = ref_v + i * n, *Pa = ref_a + i * n;
      for (int j = 0; j < n; ++j)
      {
        Q[i * n + j] = q[j];
        V[i * n + j] = y[j];
        W[i * n + j] = w[j];
      }
      if (sampled)
      {
        double a[MAXJ];
        if (measured != TRUE_STATE)
        {  // the controller's τ from measured q and the exact or filtered q̇, every ``hold`` steps
          if (k % hold == 0)
          {
            const long m = k / hold;
            if (m >= mrows_count)
              return 1;
            double zq[MAXJ], dummy[MAXJ];
            for (int j = 0; j < n; ++j)
            {
              zq[j] = q[j] + mrows[m * n + j];
              if (measured == FILTERED_VELOCITY)
              {
                vh[j] = al * vh[j] + bl * (zq[j] - zp[j]);
                zp[j] = zq[j];
              }
              else
                vh[j] = y[j];
            }
            for (int j = 0; j < n; ++j)
              law.eval(j, zq[j] - Pq[j], vh[j] - Pv[j], Pa[j], z[j], a[j], dummy[j], g[j]);
            torque(zq, vh, a, t);
            if (stateful)
              for (int j = 0; j < n; ++j)
                z[j] = z[j] + hs * g[j];
          }
          for (int j = 0; j < n; ++j)  // the true σ, for the record
            law.eval(j, q[j] - Pq[j], y[j] - Pv[j], Pa[j], z[j], a[j], s[j], g[j]);
        }
        else
        {  // σ at t_k on every step; τ only every ``hold`` steps, then held
          for (int j = 0; j < n; ++j)
            law.eval(j, q[j] - Pq[j], y[j] - Pv[j], Pa[j], z[j], a[j], s[j], g[j]);
          if (k % hold == 0)
          {
            torque(q, y, a, t);
            if (stateful)
              for (int j = 0; j < n; ++j)
                z[j] = z[j] + hs * g[j];
          }
        }
        for (int j = 0; j < n; ++j)
        {
          S[i * n + j] = s[j];
          T[i * n + j] = t[j];
        }
        if (!act.friction)  // else each stage sets τ_net at its own velocity
          for (int j = 0; j < n; ++j)
            ta[j] = act.net(t[j], w[j], 0.0, j);
      }
      stage(q, y, z, Pq, Pv, Pa, w, t, s, g1, acc1);
      if (!sampled)
        for (int j = 0; j < n; ++j)
        {
          S[i * n + j] = s[j];
          T[i * n + j] = t[j];
        }
      const double *Mq = mid_q + i * n, *Mv = mid_v + i * n, *Ma = mid_a + i * n;
      for (int j = 0; j < n; ++j)
      {
        p[j] = q[j] + h2 * y[j];
        u[j] = y[j] + h2 * acc1[j];
      }
      if (rk_z)
        for (int j = 0; j < n; ++j)
          z2[j] = z[j] + h2 * g1[j];
      stage(p, u, z2, Mq, Mv, Ma, w, t, s, g2, acc2);
      for (int j = 0; j < n; ++j)
      {
        pp[j] = q[j] + h2 * u[j];
        uu[j] = y[j] + h2 * acc2[j];
      }
      if (rk_z)
        for (int j = 0; j < n; ++j)
          z3[j] = z[j] + h2 * g2[j];
      stage(pp, uu, z3, Mq, Mv, Ma, w, t, s, g3, acc3);
      const double *Nq = ref_q + (i + 1) * n, *Nv = ref_v + (i + 1) * n, *Na = ref_a + (i + 1) * n;
      for (int j = 0; j < n; ++j)
      {
        ppp[j] = q[j] + h * uu[j];
        uuu[j] = y[j] + h * acc3[j];
      }
      if (rk_z)
        for (int j = 0; j < n; ++j)
          z4[j] = z[j] + h * g3[j];
      stage(ppp, uuu, z4, Nq, Nv, Na, w, t, s, g4, acc4);
      for (int j = 0; j < n; ++j)
        q[j] = q[j] + h6 * (y[j] + 2.0 * u[j] + 2.0 * uu[j] + uuu[j]);
      for (int j = 0; j < n; ++j)
        y[j] = y[j] + h6 * (acc1[j] + 2.0 * acc2[j] + 2.0 * acc3[j] + acc4[j]);
      if (rk_z)
        for (int j = 0; j < n; ++j)
          z[j] = z[j] + h6 * (g1[j] + 2.0 * g2[j] + 2.0 * g3[j] + g4[j]);
    }
    if (stateful)
      for (int j = 0; j < n; ++j)
        zs[j] = z[j];
    for (int j = 0; j < n; ++j)
    {
      x[n + j] = y[j];
      tau[j] = t[j];
      if (measured != TRUE_STATE)
      {
        est[j] = zp[j];
        est[n + j] = vh[j];
      }
    }
    return 0;
  }

  // ---- the accurate integrator's right-hand side and its Jacobian -------------------------------------
  // J = ∂f/∂x and ∂f/∂t of the continuous-control right-hand side at (t, x), f = (q̇, q̈),
  // q̈ = ABA_plant(q, q̇, sat(RNEA_nominal(q, q̇, a(q, q̇, t))) + w − friction(q̇)). The law's part,
  // where the regularised powers make the loop stiff (slopes up to ~ε^(p−1)), is exact:
  // ∂q̈/∂a = M_plant⁻¹·S·M_nominal (S: the joints whose torque is not clipped) times the law's
  // ∂a/∂e, ∂a/∂ė (Law::slopes) and ∂a/∂t = −∂a/∂e·q̇_d − ∂a/∂ė·q̈_d + q⃛_d; the smooth rest (the
  // models' own dependence on q and q̇ at a fixed a) by forward differences. A stateful law (the
  // STA) adds its integrator to the state, x = (q, q̇, z): ∂a_j/∂z_j = 1, and its rate
  // ż_j = −β·w(s_j) has ∂ż/∂e = −β·w'(s)·λ, ∂ż/∂ė = −β·w'(s), ∂ż/∂t = −β·w'(s)·(−q̈_d − λq̇_d).
  void jacobian(double t_, const Vec & x, const double * w, Eigen::MatrixXd & J, Vec & ft)
  {
    const double *q = x.data(), *v = x.data() + n;
    const bool with_z = x.size() > 2 * n;
    double qd[MAXJ], vd[MAXJ], ad[MAXJ], jd[MAXJ], a[MAXJ], s[MAXJ], dae[MAXJ], dad[MAXJ], t[MAXJ], g[MAXJ];
    ref.at(t_, n, qd, vd, ad);
    ref.jerk(t_, n, jd);
    for (int j = 0; j < n; ++j)
    {
      law.eval(j, q[j] - qd[j], v[j] - vd[j], ad[j], with_z ? x[2 * n + j] : 0.0, a[j], s[j], g[j]);
      law.slopes(j, q[j] - qd[j], v[j] - vd[j], dae[j], dad[j]);
    }
    // q̈ at a fixed a, and which joints' torques pass the saturation
    auto fixed = [&](const double * qq, const double * vv, double * acc) {
      torque(qq, vv, a, t);
      for (int j = 0; j < n; ++j)
        ta[j] = act.net(t[j], w[j], vv[j], j);
      forward(qq, vv, acc);
    };
    double g0[MAXJ], g1[MAXJ], pass[MAXJ];
    fixed(q, v, g0);
    for (int j = 0; j < n; ++j)
      pass[j] = (!act.saturate || std::fabs(nominal->data.tau[j]) < act.limit[j]) ? 1.0 : 0.0;
    J.setZero();
    for (int j = 0; j < n; ++j)
      J(j, n + j) = 1.0;
    Vec xd = x;
    for (int i = 0; i < 2 * n; ++i)
    {
      const double delta = 1.4901161193847656e-08 * std::max(1.0, std::fabs(x[i]));
      xd[i] = x[i] + delta;
      fixed(xd.data(), xd.data() + n, g1);
      xd[i] = x[i];
      for (int j = 0; j < n; ++j)
        J(n + j, i) = (g1[j] - g0[j]) / delta;
    }
    // the law's part: B = M_plant⁻¹·S·M_nominal
    for (int j = 0; j < n; ++j)
      qa[j] = q[j];
    pinocchio::crba(nominal->model, nominal->data, qa);
    Eigen::MatrixXd Mn = nominal->data.M.selfadjointView<Eigen::Upper>();
    plant->at(q);
    pinocchio::crba(plant->model, plant->data, qa);
    Eigen::MatrixXd Mp = plant->data.M.selfadjointView<Eigen::Upper>();
    for (int j = 0; j < n; ++j)
      Mn.row(j) *= pass[j];
    const Eigen::MatrixXd B = Mp.llt().solve(Mn);
    Vec dat(n);
    for (int j = 0; j < n; ++j)
    {
      J.block(n, j, n, 1) += B.col(j) * dae[j];
      J.block(n, n + j, n, 1) += B.col(j) * dad[j];
      dat[j] = -dae[j] * vd[j] - dad[j] * ad[j] + jd[j];
    }
    ft.setZero();
    ft.segment(n, n) = B * dat;
    if (with_z)
      for (int j = 0; j < n; ++j)
      {
        J.block(n, 2 * n + j, n, 1) += B.col(j);
        const double k = -law.sta_beta[j] * law.dw(s[j]);
        J(2 * n + j, j) = k * law.lam[j];
        J(2 * n + j, n + j) = k;
        ft[2 * n + j] = k * (-ad[j] - law.lam[j] * vd[j]);
      }
  }

  // ---- the accurate integrator's right-hand side ----------------------------------------------------
  // ẋ = (q̇, q̈) at time t with the noise w: continuous control τ = the law at (t, q, q̇) (held =
  // nullptr), sampled control the held τ_act; σ and τ_act are returned when asked for. With a
  // stateful law in continuous control x = (q, q̇, z) and ẋ = (q̇, q̈, ż).
  void rhs(double t_, const double * xs, const double * w, const double * held, double * dx, double * sigma = nullptr,
           double * tau_out = nullptr)
  {
    const double *q = xs, *v = xs + n;
    double t[MAXJ];
    if (held == nullptr)
    {
      double qd[MAXJ], vd[MAXJ], ad[MAXJ], a[MAXJ], s[MAXJ], g[MAXJ];
      const bool with_z = law.stateful();
      ref.at(t_, n, qd, vd, ad);
      for (int j = 0; j < n; ++j)
        law.eval(j, q[j] - qd[j], v[j] - vd[j], ad[j], with_z ? xs[2 * n + j] : 0.0, a[j], s[j], g[j]);
      if (with_z)
        for (int j = 0; j < n; ++j)
          dx[2 * n + j] = g[j];
      torque(q, v, a, t);
      if (sigma)
        for (int j = 0; j < n; ++j)
          sigma[j] = s[j];
    }
    else
      for (int j = 0; j < n; ++j)
        t[j] = held[j];
    if (tau_out)
      for (int j = 0; j < n; ++j)
        tau_out[j] = t[j];
    for (int j = 0; j < n; ++j)
      ta[j] = act.net(t[j], w[j], v[j], j);
    forward(q, v, dx + n);
    for (int j = 0; j < n; ++j)
      dx[j] = v[j];
  }
};

// ---- the accurate integrator: RODAS4 -------------------------------------------------------------
// Hairer & Wanner's RODAS4 (Solving ODEs II, §IV.7): a Rosenbrock method of order 4 with an embedded
// order-3 solution, L-stable and stiffly accurate, in the form of their code rodas.f: with
// E = I/(hγ) − J, for i = 1 … 6
//     E·k_i = f(t + c_i h, y + Σ_j a_ij k_j) + Σ_j (C_ij/h)·k_j + h·d_i·∂f/∂t,
// y_new = y + Σ_j a_6j k_j + k_6 and the error estimate is k_6. J = ∂f/∂y and ∂f/∂t are forward
// differences. A linearly implicit method: one LU of E per step, no Newton iterations, so it
// keeps its order where the regularised powers make the loop stiff.
namespace rodas4 {
constexpr double gamma = 0.25;
constexpr double a[6][5] = {
  {0, 0, 0, 0, 0},
  {1.544, 0, 0, 0, 0},
  {0.9466785280815826, 0.2557011698983284, 0, 0, 0},
  {3.314825187068521, 2.896124015972201, 0.9986419139977817, 0, 0},
  {1.221224509226641, 6.019134481288629, 12.53708332932087, -0.687886036105895, 0},
  {1.221224509226641, 6.019134481288629, 12.53708332932087, -0.687886036105895, 1}};
constexpr double C[6][5] = {
  {0, 0, 0, 0, 0},
  {-5.6688, 0, 0, 0, 0},
  {-2.430093356833875, -0.2063599157091915, 0, 0, 0},
  {-0.1073529058151375, -9.594562251023355, -20.47028614809616, 0, 0},
  {7.496443313967647, -10.24680431464352, -33.99990352819905, 11.7089089320616, 0},
  {8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136, -6.058818238834054}};
constexpr double c[6] = {0, 0.386, 0.21, 0.63, 1, 1};
constexpr double d[6] = {0.25, -0.1043, 0.1035, -0.0362, 0, 0};
}  // namespace rodas4

struct Accurate
{
  Loop * loop;
  int m;  // 2n
  double rtol, atol;
  double q_limit, v_limit;  // |q|, |q̇| beyond which the run has diverged (app/core/sim/simulate.py)
  double h_next;  // the step the controller proposes for the next step, s
  long accepted = 0, rejected = 0, evaluations = 0;

  // m = 2n, or 3n with a stateful law's integrator in continuous control (sampled: z is updated
  // at the samples by the caller, app/core/sim/accurate.py)
  Accurate(Loop * l, double rtol_, double atol_, double h0, double q_lim, double v_lim)
  : loop(l), m((l->law.stateful() && !l->sampled ? 3 : 2) * l->n), rtol(rtol_), atol(atol_), q_limit(q_lim), v_limit(v_lim),
    h_next(h0)
  {
  }

  bool inside(const Vec & y) const
  {
    const int n = loop->n;
    for (int j = 0; j < n; ++j)
      if (!(std::fabs(y[j]) <= q_limit) || !(std::fabs(y[n + j]) <= v_limit))
        return false;
    return true;
  }

  void f(double t, const Vec & y, const double * w, const double * held, Vec & out)
  {
    ++evaluations;
    loop->rhs(t, y.data(), w, held, out.data());
  }

  // One step of size h from (t, y): y_new and the error norm (RMS of k_6 over atol + rtol·|y|).
  double step(double t, const Vec & y, double h, const double * w, const double * held, const Vec & f0,
              const Eigen::MatrixXd & J, const Vec & ft, Vec & ynew)
  {
    using namespace rodas4;
    Eigen::MatrixXd E = -J;
    E.diagonal().array() += 1.0 / (h * gamma);
    Eigen::PartialPivLU<Eigen::MatrixXd> lu(E);
    Vec k[6], yi(m), fi(m), rhs(m);
    for (int i = 0; i < 6; ++i)
    {
      if (i == 0)
        fi = f0;
      else
      {
        yi = y;
        for (int j = 0; j < i; ++j)
          yi += a[i][j] * k[j];
        f(t + c[i] * h, yi, w, held, fi);
      }
      rhs = fi + (h * d[i]) * ft;
      for (int j = 0; j < i; ++j)
        rhs += (C[i][j] / h) * k[j];
      k[i] = lu.solve(rhs);
    }
    ynew = y;
    for (int j = 0; j < 5; ++j)
      ynew += a[5][j] * k[j];
    ynew += k[5];
    double sum = 0.0;
    for (int i = 0; i < m; ++i)
    {
      const double sc = atol + rtol * std::max(std::fabs(y[i]), std::fabs(ynew[i]));
      const double r = k[5][i] / sc;
      sum += r * r;
    }
    return std::sqrt(sum / m);
  }

  // Integrate from t0 to t1 (> t0) with the noise w and the held τ (or nullptr: continuous law).
  // Returns 0; 2 when the step size collapses (below 1e-12 s); 4 when the state leaves the limits.
  int advance(double t0, double t1, Vec & y, const double * w, const double * held)
  {
    double t = t0;
    Vec f0(m), ft(m), fy(m), yd(m), ynew(m);
    Eigen::MatrixXd J(m, m);
    while (t < t1)
    {
      double h = std::min(h_next, t1 - t);
      if (t1 - t - h < 1e-3 * h)  // no sliver of a step left before t1
        h = t1 - t;
      // J = ∂f/∂y and ∂f/∂t at (t, y): the law's part exact (Loop::jacobian) where the law is in
      // f with regularised powers, else forward differences (held torque: f is smooth in y, and
      // does not depend on t)
      f(t, y, w, held, f0);
      if (held == nullptr && loop->law.eps2 > 0.0)
      {
        loop->jacobian(t, y, w, J, ft);
        evaluations += 2 * loop->n + 1;
      }
      else
      {
        for (int i = 0; i < m; ++i)
        {
          const double delta = 1.4901161193847656e-08 * std::max(1.0, std::fabs(y[i]));
          yd = y;
          yd[i] += delta;
          f(t, yd, w, held, fy);
          J.col(i) = (fy - f0) / delta;
        }
        ft.setZero();
        if (held == nullptr)
        {
          const double delta = 1.4901161193847656e-08 * std::max(1.0, std::fabs(t));
          f(t + delta, y, w, held, fy);
          ft = (fy - f0) / delta;
        }
      }
      while (true)
      {
        const double err = step(t, y, h, w, held, f0, J, ft, ynew);
        const bool ok = std::isfinite(err) && err <= 1.0;
        double fac = std::isfinite(err) ? 0.9 * std::pow(std::max(err, 1e-10), -0.25) : 0.2;
        fac = std::min(6.0, std::max(0.2, fac));
        if (ok)
        {
          ++accepted;
          const bool last = h >= t1 - t;  // this step lands on t1 (not one shortened by a rejection)
          t = last ? t1 : t + h;
          y = ynew;
          if (!inside(y))
            return 4;
          // a step cut short to land on t1 does not shrink the next one
          h_next = last && fac >= 1.0 ? std::max(h_next, h * fac) : h * fac;
          break;
        }
        ++rejected;
        h *= std::min(fac, 0.5);
        if (h < 1e-12)
          return 2;
      }
    }
    return 0;
  }
};

}  // namespace tsmc

// ---- the C ABI ----------------------------------------------------------------------------------------
// Errors never cross it as C++ exceptions: a function returns nullptr or a non-zero code and
// tsmc_error() says why.
namespace {
thread_local char last_error[512] = "";
void set_error(const char * what)
{
  std::snprintf(last_error, sizeof last_error, "%s", what);
}
}  // namespace

// the library is built with -fvisibility=hidden: only these functions are its interface
#pragma GCC visibility push(default)
extern "C" {

const char * tsmc_error() { return last_error; }

int tsmc_max_joints() { return tsmc::MAXJ; }

// An arm model from the arrays of a Pinocchio model (compiled.py, export_model): joints 1 … nj−1
// with their parent, kind (0 RX, 1 RY, 2 RZ, 3 revolute about ``axes``), placement in the parent
// (rotation, row-major, then translation: 12 numbers), inertia (mass, centre of mass, rotational
// inertia about it row-major: 13 numbers); the armature per velocity; gravity (3).
void * tsmc_arm_new(int nj, const int * parents, const int * kinds, const double * axes, const double * placements,
                    const double * inertias, const double * armature, const double * gravity, int load_joint,
                    double load_mass, double load_amplitude, int load_index)
{
  try
  {
    tsmc::Model model;
    for (int i = 1; i < nj; ++i)
    {
      const double * P = placements + 12 * i;
      Eigen::Matrix3d R;
      R << P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8];
      const pinocchio::SE3 placement(R, Eigen::Vector3d(P[9], P[10], P[11]));
      const std::string name = "joint" + std::to_string(i);
      pinocchio::JointIndex id;
      switch (kinds[i])
      {
      case 0:
        id = model.addJoint(parents[i], tsmc::RevoluteJoints<double, 0>::JointModelRX(), placement, name);
        break;
      case 1:
        id = model.addJoint(parents[i], tsmc::RevoluteJoints<double, 0>::JointModelRY(), placement, name);
        break;
      case 2:
        id = model.addJoint(parents[i], tsmc::RevoluteJoints<double, 0>::JointModelRZ(), placement, name);
        break;
      case 3:
        id = model.addJoint(
          parents[i],
          tsmc::RevoluteJoints<double, 0>::JointModelRevoluteUnaligned(Eigen::Vector3d(axes[3 * i], axes[3 * i + 1], axes[3 * i + 2])),
          placement, name);
        break;
      default:
        set_error("unknown joint kind");
        return nullptr;
      }
      const double * I = inertias + 13 * i;
      Eigen::Matrix3d rot;
      rot << I[4], I[5], I[6], I[7], I[8], I[9], I[10], I[11], I[12];
      model.inertias[id] = pinocchio::Inertia(I[0], Eigen::Vector3d(I[1], I[2], I[3]), rot);
    }
    if (model.nv > tsmc::MAXJ)
    {
      set_error("too many joints");
      return nullptr;
    }
    for (int k = 0; k < model.nv; ++k)
      model.armature[k] = armature[k];
    model.gravity.linear(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]));
    auto * arm = new tsmc::Arm(model);
    arm->load_joint = load_joint;
    arm->load_mass = load_mass;
    arm->load_amplitude = load_amplitude;
    arm->load_index = load_index;
    if (load_joint >= 0)
      arm->model.inertias[load_joint].mass() = load_mass;
    return arm;
  }
  catch (const std::exception & exc)
  {
    set_error(exc.what());
    return nullptr;
  }
}

void tsmc_arm_free(void * arm) { delete static_cast<tsmc::Arm *>(arm); }

// τ = RNEA(q, q̇, a) and q̈ = ABA(q, q̇, τ) of one arm (the tests compare them with Pinocchio's Python)
void tsmc_arm_rnea(void * arm_, const double * q, const double * v, const double * a, double * out)
{
  auto * arm = static_cast<tsmc::Arm *>(arm_);
  const int n = arm->model.nv;
  arm->at(q);
  pinocchio::rnea(arm->model, arm->data, Eigen::Map<const tsmc::Vec>(q, n), Eigen::Map<const tsmc::Vec>(v, n),
                  Eigen::Map<const tsmc::Vec>(a, n));
  for (int j = 0; j < n; ++j)
    out[j] = arm->data.tau[j];
}

void tsmc_arm_aba(void * arm_, const double * q, const double * v, const double * tau, double * out)
{
  auto * arm = static_cast<tsmc::Arm *>(arm_);
  const int n = arm->model.nv;
  arm->at(q);
  pinocchio::aba(arm->model, arm->data, Eigen::Map<const tsmc::Vec>(q, n), Eigen::Map<const tsmc::Vec>(v, n),
                 Eigen::Map<const tsmc::Vec>(tau, n));
  for (int j = 0; j < n; ++j)
    out[j] = arm->data.ddq[j];
}

// The compiled floor (bench/bench_sim.py): seconds for ``rnea_calls`` RNEA on the nominal arm and
// ``aba_calls`` ABA on the plant at (q, q̇), in a tight loop.
double tsmc_floor(void * nominal_, void * plant_, long rnea_calls, long aba_calls, const double * q, const double * v)
{
  auto * nominal = static_cast<tsmc::Arm *>(nominal_);
  auto * plant = static_cast<tsmc::Arm *>(plant_);
  const int n = nominal->model.nv;
  tsmc::Vec Q = Eigen::Map<const tsmc::Vec>(q, n), V = Eigen::Map<const tsmc::Vec>(v, n), A = tsmc::Vec::Zero(n);
  const auto start = std::chrono::steady_clock::now();
  for (long i = 0; i < rnea_calls; ++i)
  {
    Q[0] += 1e-12;  // not a loop-invariant call
    pinocchio::rnea(nominal->model, nominal->data, Q, V, A);
  }
  for (long i = 0; i < aba_calls; ++i)
  {
    Q[0] += 1e-12;
    plant->at(Q.data());
    pinocchio::aba(plant->model, plant->data, Q, V, A);
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// The settings of one loop, as compiled.py's Spec (a ctypes.Structure of the same layout).
struct tsmc_spec
{
  int n, sampled, measured;
  double h, al, bl;
  tsmc::Law law;
  tsmc::Actuators act;
  tsmc::Reference ref;
};

void * tsmc_loop_new(const tsmc_spec * spec, void * nominal, void * plant)
{
  try
  {
    auto * loop = new tsmc::Loop(spec->n, static_cast<tsmc::Arm *>(nominal), static_cast<tsmc::Arm *>(plant));
    loop->sampled = spec->sampled;
    loop->measured = spec->measured;
    loop->h = spec->h;
    loop->h2 = 0.5 * spec->h;
    loop->h6 = spec->h / 6.0;
    loop->al = spec->al;
    loop->bl = spec->bl;
    loop->law = spec->law;
    loop->act = spec->act;
    loop->ref = spec->ref;
    return loop;
  }
  catch (const std::exception & exc)
  {
    set_error(exc.what());
    return nullptr;
  }
}

void tsmc_loop_free(void * loop) { delete static_cast<tsmc::Loop *>(loop); }

int tsmc_loop_run(void * loop, long k0, long steps, double * x, double * tau, double * est, const double * ref_q,
                  const double * ref_v, const double * ref_a, const double * mid_q, const double * mid_v,
                  const double * mid_a, const double * noise, long noise_rows, double spn, long hold,
                  const double * mrows, long mrows_count, double * Q, double * V, double * S, double * T, double * W,
                  double * z)
{
  try
  {
    return static_cast<tsmc::Loop *>(loop)->run(k0, steps, x, tau, est, ref_q, ref_v, ref_a, mid_q, mid_v, mid_a, noise,
                                                  noise_rows, spn, hold, mrows, mrows_count, Q, V, S, T, W, z);
  }
  catch (const std::exception & exc)
  {
    set_error(exc.what());
    return 3;
  }
}

// The law's τ_act and σ at (t, q, q̇) as the controller sees it (the accurate integrator's records
// and its sampled controller): the reference at t; a stateful law at its integrator z (nullptr: 0),
// its rate ż into ``rate`` (nullptr: not asked for).
void tsmc_loop_law(void * loop_, double t, const double * q, const double * v, const double * z, double * tau, double * sigma,
                   double * rate)
{
  auto * loop = static_cast<tsmc::Loop *>(loop_);
  const int n = loop->n;
  double qd[tsmc::MAXJ], vd[tsmc::MAXJ], ad[tsmc::MAXJ], a[tsmc::MAXJ], g[tsmc::MAXJ];
  loop->ref.at(t, n, qd, vd, ad);
  for (int j = 0; j < n; ++j)
  {
    g[j] = 0.0;
    loop->law.eval(j, q[j] - qd[j], v[j] - vd[j], ad[j], z ? z[j] : 0.0, a[j], sigma[j], g[j]);
    if (rate)
      rate[j] = g[j];
  }
  loop->torque(q, v, a, tau);
}

void * tsmc_accurate_new(void * loop, double rtol, double atol, double h0, double q_limit, double v_limit)
{
  return new tsmc::Accurate(static_cast<tsmc::Loop *>(loop), rtol, atol, h0, q_limit, v_limit);
}

void tsmc_accurate_free(void * acc) { delete static_cast<tsmc::Accurate *>(acc); }

// Integrate over the grid t_k = k·dt from k to stop with the noise row w and the held τ (nullptr:
// continuous law), recording at t_k … t_{stop−1} (and t_stop when ``last``) the state into Q, V,
// the law's σ into S and the actuators' torque (the law's, or the held one) into T (rows from 0);
// x in/out; counts = (accepted steps, rejected steps, right-hand sides) so far. Returns 0, or 2 (the
// step size collapsed) or 4 (the state left the limits) with ``done`` the rows recorded.
int tsmc_accurate_segment(void * acc_, long k, long stop, double dt, double * x, const double * w, const double * held,
                          int last, double * Q, double * V, double * S, double * T, long * done, long * counts)
{
  auto * acc = static_cast<tsmc::Accurate *>(acc_);
  tsmc::Loop * loop = acc->loop;
  const int n = loop->n;
  tsmc::Vec y = Eigen::Map<tsmc::Vec>(x, acc->m);  // (q, q̇) or (q, q̇, z)
  const double * z = acc->m > 2 * n ? y.data() + 2 * n : nullptr;
  *done = 0;
  int code = 0;
  try
  {
    for (long kk = k; kk <= stop; ++kk)
    {
      if (kk < stop || last)
      {
        const long r = kk - k;
        tsmc_loop_law(loop, kk * dt, y.data(), y.data() + n, z, T + r * n, S + r * n, nullptr);
        for (int j = 0; j < n; ++j)
        {
          Q[r * n + j] = y[j];
          V[r * n + j] = y[n + j];
          if (held != nullptr)
            T[r * n + j] = held[j];
        }
        *done = r + 1;
      }
      if (kk == stop)
        break;
      code = acc->advance(kk * dt, (kk + 1) * dt, y, w, held);
      if (code)
        break;
    }
  }
  catch (const std::exception & exc)
  {
    set_error(exc.what());
    code = 3;
  }
  for (int i = 0; i < acc->m; ++i)
    x[i] = y[i];
  counts[0] = acc->accepted;
  counts[1] = acc->rejected;
  counts[2] = acc->evaluations;
  return code;
}

}  // extern "C"
#pragma GCC visibility pop
