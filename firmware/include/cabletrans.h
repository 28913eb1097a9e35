/*
 * cabletrans firmware: the payload-transport controller of one Crazyflie.
 *
 * C99, float32 only, no dynamic memory. One call per control tick turns the measured states
 * (own state, the payload, the team's positions) and the payload reference into thrust,
 * torques, motor forces and the desired cable force. The same code runs on the STM32F405
 * and, through Python bindings, inside the simulator.
 *
 * Conventions (docs/physics.md): world z up, gravity (0, 0, -g); quaternions (x, y, z, w),
 * body to world; mu_i is the force of cable i on the payload; a hyperplane on robot i's cable
 * force is normal . mu_i + offset <= 0.
 */
#ifndef CABLETRANS_H
#define CABLETRANS_H

#ifdef __cplusplus
extern "C" {
#endif

#define CT_MAX_ROBOTS 10          /* team size limit */
#define CT_MAX_HYPERPLANES 4       /* given hyperplanes per robot */
/* QP rows: given, automatic pairs (2 per pair), tension polytope (14 per robot), lift (1 per robot) */
#define CT_QP_MAX_ROWS (CT_MAX_ROBOTS * CT_MAX_HYPERPLANES + CT_MAX_ROBOTS * (CT_MAX_ROBOTS - 1) + 15 * CT_MAX_ROBOTS)
/* an active set never needs more rows than the free dimensions: 3 per robot minus the 3 equalities */
#define CT_QP_MAX_ACTIVE (3 * CT_MAX_ROBOTS - 3)
/* the QP factors the active rows of point-mass teams up to this size densely (qp.c) */
#define CT_QP_DENSE_TEAM 3
/* a rigid payload's team size limit: its QP is always factored densely */
#define CT_RIGID_MAX_ROBOTS 6
/* the dense factor's rows: a rigid team's free dimensions, 3 per robot minus the wrench's
   rank (at least 3), cover a small point-mass team's */
#define CT_QP_DENSE_ACTIVE (3 * CT_RIGID_MAX_ROBOTS - 3)

typedef struct { float x, y, z; } ct_vec3;
typedef struct { float x, y, z, w; } ct_quat;

typedef struct {
  ct_vec3 normal;
  float offset; /* N */
} ct_hyperplane;

enum ct_allocation { CT_ALLOC_MIN_NORM = 0, CT_ALLOC_QP = 1 };
enum ct_payload_type { CT_PAYLOAD_POINT = 0, CT_PAYLOAD_RIGID = 1 };
/* what the mixer gives up when a motor would exceed max_motor_force */
enum ct_saturation {
  CT_SATURATION_CLIP = 0,     /* each motor clipped to [0, max] on its own */
  CT_SATURATION_CRAZYFLIE = 1 /* every motor lowered by the excess, as crazyflie-firmware's power distribution */
};
enum ct_acceleration { CT_ACC_REFERENCE = 0, CT_ACC_ZERO = 1, CT_ACC_ESTIMATED = 2 };
enum ct_qp_status { CT_QP_SOLVED = 0, CT_QP_INFEASIBLE = 1, CT_QP_MAX_ITER = 2, CT_QP_BAD_INPUT = 3 };
/* what the allocation used when the QP was not solved */
enum ct_qp_fallback { CT_FALLBACK_NONE = 0, CT_FALLBACK_LAST_FEASIBLE = 1, CT_FALLBACK_MIN_NORM = 2 };

/* Everything that is set once before flight (parameters on board). */
typedef struct {
  /* this robot */
  float mass;                /* kg */
  ct_vec3 inertia;           /* kg m^2, diagonal */
  float arm_length;          /* m */
  float torque_thrust_ratio; /* m */
  float max_motor_force;     /* N per motor */
  int saturation;            /* enum ct_saturation */
  float gravity;             /* m/s^2, magnitude */
  float dt;                  /* s, control period */
  ct_vec3 kr, komega;        /* attitude gains: N m/rad, N m s/rad */
  ct_vec3 kp, kd, ki;        /* single-robot position gains: 1/s^2, 1/s, 1/s^3 */

  /* the team and the payload */
  int team_size;
  int index;                 /* this robot's row in the team */
  float payload_mass;        /* kg */
  float cable_length;        /* m, this robot's cable */
  ct_vec3 payload_kp, payload_kd, payload_ki;
  ct_vec3 kq, kw;            /* cable gains: 1/s^2, 1/s */
  int acceleration;          /* enum ct_acceleration */
  float payload_velocity_alpha; /* ct_track_update's low-pass weight of the previous velocity */
  float payload_acceleration_alpha; /* estimated acceleration's low-pass weight of the previous estimate */
  int allocation;            /* enum ct_allocation */
  /* a rigid payload (the seed's Sec. II-C.2): its cables meet it at the attachment points */
  int payload_type;          /* enum ct_payload_type */
  ct_vec3 payload_inertia;   /* kg m^2, principal moments (body frame) */
  ct_vec3 payload_kr, payload_komega; /* its attitude gains: N m/rad, N m s/rad */
  ct_vec3 attachments[CT_MAX_ROBOTS]; /* m, body frame, every robot's (team order) */

  /* QP allocation */
  int hyperplane_count[CT_MAX_ROBOTS];
  ct_hyperplane hyperplanes[CT_MAX_ROBOTS][CT_MAX_HYPERPLANES];
  int auto_hyperplanes;       /* nonzero: a separating hyperplane per pair, every tick */
  float safety_angle;        /* rad */
  float smoothing;           /* lambda of lambda |mu - mu_prev|^2 */
  float max_tension;         /* N, <= 0: none */
  float max_lift;            /* N, vertical force per cable, <= 0: none */
  float qp_tolerance;        /* N */
  int qp_max_iterations;
  int qp_work_limit;         /* a solve's work bound (ct_qp.work_limit) */
} ct_params;

/* What the controller is asked to do this tick (ct_setpoint_input decides it from a setpoint). */
enum ct_command {
  CT_COMMAND_TRACK = 0,    /* track ref_position, ref_velocity, ref_acceleration, ref_yaw */
  CT_COMMAND_STOP = 1,     /* no thrust, no torque; the controller forgets its memory */
  CT_COMMAND_ATTITUDE = 2  /* ref_thrust along the attitude ref_roll, ref_pitch, ref_yaw */
};

/* What the robot measures and receives each tick. */
typedef struct {
  ct_vec3 position, velocity;   /* own, m, m/s */
  ct_quat attitude;
  ct_vec3 body_rate;            /* rad/s, body frame */
  ct_vec3 payload_position, payload_velocity;
  ct_quat payload_attitude;     /* a rigid payload's, body to world */
  ct_vec3 payload_body_rate;    /* rad/s, its body frame */
  ct_vec3 team_positions[CT_MAX_ROBOTS]; /* every robot, team order (own included) */
  int command;                  /* enum ct_command */
  ct_vec3 ref_position, ref_velocity, ref_acceleration;
  float ref_yaw;                /* rad */
  float ref_roll, ref_pitch;    /* rad, CT_COMMAND_ATTITUDE (roll about x, then pitch about y) */
  float ref_thrust;             /* N, CT_COMMAND_ATTITUDE */
  ct_quat ref_attitude;         /* a rigid payload's reference attitude (TRACK) */
  ct_vec3 ref_body_rate;        /* rad/s, the reference's steady body rate, its body frame */
} ct_input;

/* crazyflie-firmware's stab_mode_t: how a setpoint axis is meant */
enum ct_setpoint_mode { CT_MODE_DISABLE = 0, CT_MODE_ABS = 1, CT_MODE_VELOCITY = 2 };

/* A setpoint as crazyflie-firmware's commander hands it to a controller (setpoint_t), in its
   units: what the glue copies from the firmware and the SITL's commander produces. */
typedef struct {
  int mode_x, mode_y, mode_z, mode_roll, mode_pitch, mode_yaw, mode_quat; /* ct_setpoint_mode */
  ct_vec3 position;             /* m */
  ct_vec3 velocity;             /* m/s; in the body frame's heading if velocity_body */
  ct_vec3 acceleration;         /* m/s^2 */
  float roll, pitch, yaw;       /* deg, attitude; pitch in the firmware's legacy sign (nose up < 0) */
  float yaw_rate;               /* deg/s, attitudeRate.yaw */
  ct_quat quaternion;           /* attitudeQuaternion */
  float thrust;                 /* 0..65535 */
  int velocity_body;
} ct_setpoint;

typedef struct {
  float thrust;                 /* N */
  ct_vec3 torque;               /* N m, body */
  float motor_forces[4];        /* N, after mixing and limits */
  ct_quat q_desired;
  ct_vec3 mu_desired;           /* N, this robot's desired cable force */
  ct_vec3 mu[CT_MAX_ROBOTS];    /* N, the whole team's allocation */
  int qp_status;                /* enum ct_qp_status; fallback used unless SOLVED */
  int qp_iterations;
  int qp_fallback;              /* enum ct_qp_fallback */
} ct_output;

/* Warm start of the QP: the rows active at the last solution. */
typedef struct {
  int count;
  int rows[CT_QP_MAX_ACTIVE];
} ct_qp_warm;

/* One solve's working state (qp.c): kept with the QP rather than on the stabilizer task's stack. */
typedef struct {
  int n;                          /* robots */
  float share;                    /* 1 / n */
  ct_vec3 y[CT_MAX_ROBOTS];       /* unconstrained optimum on the equality */
  int dense;                      /* which factor: the dense one (small teams) or the blocks */
  int active[CT_QP_MAX_ACTIVE];   /* active rows, in the factor's order */
  float lambda[CT_QP_MAX_ACTIVE]; /* their multipliers, >= 0 */
  int slot[CT_QP_MAX_ACTIVE];     /* blocks: each active row's place in its robot's block */
  int count;
  int pending;                    /* row being added, -1 if none */
  float lambda_pending;
  float factor_row[CT_QP_DENSE_ACTIVE]; /* the dense factor's row for the row being added */
  int wanted[CT_QP_DENSE_ACTIVE];       /* a warm start's rows, while the factor is built */
} ct_qp_solver;

/* A QP of the allocation's form: minimise 1/2 sum |mu_i|^2 + smoothing sum |mu_i - prev_i|^2
   subject to sum mu_i = force, with moment: also sum arm_i x mu_i = moment_target (Eq. 3
   about the attachment points' centroid), and normal_r . mu_{robot_r} <= bound_r for every
   row r. */
typedef struct {
  int team_size;
  int rows;
  int robot[CT_QP_MAX_ROWS];
  ct_vec3 normal[CT_QP_MAX_ROWS];
  float bound[CT_QP_MAX_ROWS];
  ct_vec3 force;
  int moment;                     /* nonzero: a rigid payload's moment rows too */
  ct_vec3 arm[CT_MAX_ROBOTS];     /* m, world frame: attachment point minus centroid */
  float arm_inverse[9];           /* (sum |arm|^2 I - arm arm^T)^+, world frame, row major */
  ct_vec3 moment_target;          /* N m, world frame, about the centroid, within reach */
  float smoothing;
  ct_vec3 previous[CT_MAX_ROBOTS];
  float tolerance;
  int max_iterations;
  /* work bound W: once its warm start and steps have cost W, a solve adds no more rows and
     returns CT_QP_MAX_ITER with the active set it has, which the next solve goes on from; past
     2 W it also gives up the row it is adding, unless that is the tick's first. A step costs
     rows + 4 active rows + 10 robots, a build of the warm start's factor 4 active rows + 10
     robots (about 30 Cortex-M4 instructions a unit); <= 0: no bound */
  int work_limit;
  /* solver workspace (qp.c). Teams of up to CT_QP_DENSE_TEAM robots: the Cholesky factor of
     the active rows' Gram matrix, kept between solves with what it depends on (the robots and
     normals of the cache_count rows it factors, the team size; cache_count -1: nothing kept),
     so a warm start on the same rows reuses it. Larger teams: each robot's active rows (at most
     3), the Cholesky factor of their normals' Gram matrix, their orthonormal basis and the
     projector onto them (xx, xy, xz, yy, yz, zz), and the factor of the 3 x 3 matrix that
     couples the robots. */
  float chol[CT_QP_DENSE_ACTIVE * CT_QP_DENSE_ACTIVE];
  int cache_count;
  int cache_team;
  int cache_robot[CT_QP_DENSE_ACTIVE];
  ct_vec3 cache_normal[CT_QP_DENSE_ACTIVE];
  int block_count[CT_MAX_ROBOTS];
  int block_rows[CT_MAX_ROBOTS][3];
  float block_chol[CT_MAX_ROBOTS][9];
  float block_projector[CT_MAX_ROBOTS][6];
  ct_vec3 block_basis[CT_MAX_ROBOTS][3];
  float coupling_chol[9];
  unsigned char held[CT_QP_MAX_ROWS]; /* 1 for the active rows during a scan, else 0 */
  ct_qp_solver solver;
} ct_qp;

/* A rigid payload's cable geometry (wrench.c), from the attachment points r_i (body frame):
   their centroid c and the pseudo-inverse of J = sum |d_i|^2 I - d_i d_i^T, d_i = r_i - c,
   kept with the points it was computed from. */
typedef struct {
  int team_size;                     /* 0: not computed */
  ct_vec3 attachments[CT_MAX_ROBOTS];
  ct_vec3 centroid;
  float inverse[9];                  /* J^+, row major */
  float range[9];                    /* J J^+: the moments about c the cables can exert */
} ct_wrench;

/* Controller memory between ticks (one per robot; no state is shared between robots). */
typedef struct {
  ct_vec3 integral;
  ct_vec3 last_payload_velocity;
  int have_last_payload_velocity;
  ct_vec3 payload_acceleration; /* m/s^2, the estimate (acceleration estimated) */
  ct_vec3 last_mu[CT_MAX_ROBOTS];
  int have_last_mu;
  ct_qp_warm warm;
  ct_qp qp;
  ct_wrench wrench;
} ct_state;

/* The payload as the robot tracks it from the positions it receives (packed external
   positions on board): the velocity by differencing successive positions, low-pass filtered. */
typedef struct {
  ct_vec3 position;   /* m, the last position received */
  ct_vec3 velocity;   /* m/s */
  int count;          /* positions received (counts to 2) */
  ct_quat attitude;   /* a rigid payload's, the last received (ct_track_update_pose) */
  ct_vec3 body_rate;  /* rad/s, its body frame, from successive attitudes, filtered alike */
} ct_track;

/* The setpoint into in->command and in->ref_*, as the stock Lee controller reads one
   (controller_lee.c, crazyflie-firmware 2026.08), for the body the controller tracks (the robot
   for ct_single_update, the payload for ct_payload_update), which is at `tracked`:
   - yaw: velocity mode: the current yaw (in->attitude) + yaw_rate * dt; absolute: yaw; else,
     absolute quaternion: its yaw; else 0;
   - any of x, y, z absolute or velocity: CT_COMMAND_TRACK. Per axis: absolute tracks position,
     velocity and acceleration; velocity mode tracks the velocity from where the body is;
     disabled holds where it is (Lee tracks every axis once one is absolute);
   - else, z disabled and thrust < 1000: CT_COMMAND_STOP (the null setpoint, a high-level stop,
     a stop packet, a zero-thrust attitude setpoint);
   - else: CT_COMMAND_ATTITUDE at thrust / 65535 of the four motors' maximum, roll, -pitch. */
void ct_setpoint_input(const ct_params *p, const ct_setpoint *sp, ct_vec3 tracked, ct_input *in);
void ct_reset(ct_state *state);
void ct_track_reset(ct_track *track);
/* A new position, received dt s after the previous one: velocity = alpha * velocity +
   (1 - alpha) * the difference quotient. The first position gives velocity 0, the second the
   difference quotient itself; dt <= 0 changes nothing. */
void ct_track_update(ct_track *track, float alpha, ct_vec3 position, float dt);
/* The same for a rigid payload's pose: the body rate from the turn between successive
   attitudes (log(q_prev^-1 q) / dt), filtered as the velocity. */
void ct_track_update_pose(ct_track *track, float alpha, ct_vec3 position, ct_quat attitude, float dt);
/* Both controllers carry out in->command: TRACK as below, STOP as all-zero outputs with the
   state reset, ATTITUDE through the attitude loop and the mixer alone. */
/* Single-robot geometric controller (Lee 2010): tracks ref_* with the robot itself. */
void ct_single_update(const ct_params *p, ct_state *s, const ct_input *in, ct_output *out);
/* Payload cascade (seed Sec. II-C) with min-norm or QP allocation; for a rigid payload with
   its attitude loop, Eq. (3) in the allocation and the cable loop on the attachment point. */
void ct_payload_update(const ct_params *p, ct_state *s, const ct_input *in, ct_output *out);
/* The mixer: collective thrust (N) and body torque (N m) into the four motor forces (N), with
   the saturation p->saturation says. */
void ct_mix(const ct_params *p, float thrust, ct_vec3 torque, float motor_forces[4]);
/* The allocation QP alone (for tests and benchmarks); returns enum ct_qp_status. */
int ct_qp_solve(ct_qp *qp, ct_qp_warm *warm, ct_vec3 *mu, int *iterations);
/* Fill qp with the rows the controller would build for this tick. */
void ct_qp_build(const ct_params *p, const ct_input *in, ct_vec3 force, const ct_vec3 *previous, ct_qp *qp);

#ifdef __cplusplus
}
#endif
#endif
