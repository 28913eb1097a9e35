/*
 * The payload cascade as crazyflie-firmware's out-of-tree controller (CONFIG_CONTROLLER_OOT).
 *
 * stabilizer.controller selects it at the firmware's out-of-tree entry (ControllerTypeOot: 6
 * since release 2024.10, 5 up to 2023.11), which this glue publishes as the read-only parameter
 * ctrlPayload.controller; an out-of-tree build boots into it. Any other value runs a stock
 * controller, which the flight uses for takeoff and landing. This file only moves data
 * between the firmware and the library:
 *
 *   own state      state->position, velocity, attitudeQuaternion; sensors->gyro (deg/s)
 *   payload        peer localization entry of id ctrlTeam.payloadId (packed external
 *                  positions from the mocap host), through ct_track_update: the velocity by
 *                  differencing successive positions over their reception ticks, low-pass
 *                  filtered by ctrlPayload.velAlpha. A rigid payload (ctrlRigid.type 1): its
 *                  pose from the app channel (appMain below), through ct_track_update_pose,
 *                  which also differences its attitudes into its body rate
 *   reference      a rigid payload's reference attitude and body rate: the last the app
 *                  channel brought (level and still until then)
 *   team           peer localization entries of ids ctrlTeam.id0 .. id9 (own row: own state;
 *                  id 0: none, peer localization would answer with an unused all-zero entry)
 *   setpoint       every field the stock controllers read (modes, position, velocity,
 *                  acceleration, attitude, yaw rate, quaternion, thrust), turned into the
 *                  payload's reference or a stop by ct_setpoint_input as the stock Lee
 *                  controller reads a setpoint: the null setpoint of a high-level stop, a stop
 *                  packet or a zero-thrust attitude setpoint gives zero thrust
 *   output         thrust and torques (controlModeForceTorque); the firmware mixes them
 *   evidence       ctOut.ticks counts this controller's ticks (it advances only while
 *                  stabilizer.controller runs it), ctOut.command says what its last tick did
 *
 * Parameters and log variables are the lines of cabletrans_vars.def, expanded here into the
 * stock PARAM_ADD / LOG_ADD entries; entries kept by the stock firmware or only by the SITL
 * expand to nothing. It builds with crazyflie-firmware's own make (docs/firmware.md); the
 * library it calls is compiled and tested in this repository, also for Cortex-M4.
 */
#include <math.h>
#include <string.h>

#include "FreeRTOS.h"
#include "task.h"

#include "app_channel.h"
#include "autoconf.h" /* CONFIG_CONTROLLER_OOT: controller.h declares ControllerTypeOot */
#include "controller.h"
#include "log.h"
#include "param.h"
#include "peer_localization.h"
#include "stabilizer_types.h"
#include "usec_time.h"

#include "cabletrans.h"

#define CT_RATE RATE_500_HZ
#define DEG_TO_RAD 0.017453292519943295f

static ct_params s_params;
static ct_state s_state;
static ct_input s_input;
static ct_output s_output;
static ct_setpoint s_setpoint;
static ct_track s_payload;
static uint32_t s_payload_tick; /* reception tick of the payload position last tracked */

/* values kept by this glue (CT_PARAM_GLUE / CT_LOG_GLUE lines), named ct_glue_<group>_<name> */
static uint8_t ct_glue_ctrlTeam_id0, ct_glue_ctrlTeam_id1, ct_glue_ctrlTeam_id2, ct_glue_ctrlTeam_id3,
    ct_glue_ctrlTeam_id4, ct_glue_ctrlTeam_id5, ct_glue_ctrlTeam_id6, ct_glue_ctrlTeam_id7,
    ct_glue_ctrlTeam_id8, ct_glue_ctrlTeam_id9, ct_glue_ctrlTeam_payloadId;
static uint8_t ct_glue_ctrlPayload_controller = ControllerTypeOot;
static uint32_t ct_glue_ctOut_ticks;
static uint8_t ct_glue_ctOut_command;
static float ct_glue_ctrlPayload_qpUs; /* us of the last tick */

static const uint8_t *const team_ids[CT_MAX_ROBOTS] = {
    &ct_glue_ctrlTeam_id0, &ct_glue_ctrlTeam_id1, &ct_glue_ctrlTeam_id2, &ct_glue_ctrlTeam_id3,
    &ct_glue_ctrlTeam_id4, &ct_glue_ctrlTeam_id5, &ct_glue_ctrlTeam_id6, &ct_glue_ctrlTeam_id7,
    &ct_glue_ctrlTeam_id8, &ct_glue_ctrlTeam_id9,
};

/* A rigid payload's pose and reference attitude as the app channel brings them
   (cabletrans_cli/firmware/app_channel.py, docs/flight.md): one kind byte, then 7 float32.
   The app task writes them, the stabilizer task reads them, each under a critical section. */
#define CT_APP_PAYLOAD_POSE 1        /* position (m), attitude (x, y, z, w) */
#define CT_APP_ATTITUDE_REFERENCE 2  /* attitude (x, y, z, w), body rate (rad/s) */
#define CT_APP_SIZE (1 + 7 * 4)
static float s_app_pose[7], s_app_reference[7] = {0.0f, 0.0f, 0.0f, 1.0f, 0.0f, 0.0f, 0.0f};
static uint32_t s_app_pose_tick, s_app_pose_count; /* reception tick, poses received */
static uint32_t s_pose_count;                       /* the count of the pose last tracked */

void appMain(void)
{
  /* the app layer's task: the controller itself runs in the stabilizer task */
  uint8_t data[APPCHANNEL_MTU];
  while (1) {
    const size_t size = appchannelReceiveDataPacket(data, sizeof(data), APPCHANNEL_WAIT_FOREVER);
    if (size != CT_APP_SIZE || (data[0] != CT_APP_PAYLOAD_POSE && data[0] != CT_APP_ATTITUDE_REFERENCE)) {
      continue;
    }
    float values[7];
    memcpy(values, data + 1, sizeof(values));
    int finite = 1;
    for (int k = 0; k < 7; k++) finite = finite && isfinite(values[k]);
    if (!finite) {
      continue;
    }
    taskENTER_CRITICAL();
    if (data[0] == CT_APP_PAYLOAD_POSE) {
      memcpy(s_app_pose, values, sizeof(values));
      s_app_pose_tick = xTaskGetTickCount();
      s_app_pose_count++;
    } else {
      memcpy(s_app_reference, values, sizeof(values));
    }
    taskEXIT_CRITICAL();
  }
}

void controllerOutOfTreeInit(void)
{
  /* table defaults first, as the SITL boots them; the flight uploads the spec's values */
#define CT_PARAM(group, name, type, access, field, value, min, max, unit, meaning) s_params.field = (value);
#define CT_PARAM_STOCK(group, name, type, access, value, min, max, unit, meaning)
#define CT_PARAM_GLUE(group, name, type, access, value, min, max, unit, meaning)
#define CT_LOG(group, name, type, st, field, unit, meaning)
#define CT_LOG_GLUE(group, name, type, unit, meaning)
#define CT_LOG_STOCK(group, name, type, unit, meaning)
#define CT_LOG_SITL(group, name, type, unit, meaning)
#define CT_PARAM_GROUP_START(group)
#define CT_PARAM_GROUP_STOP(group)
#define CT_LOG_GROUP_START(group)
#define CT_LOG_GROUP_STOP(group)
  static bool defaults_done = false;
  if (!defaults_done) {
#include "cabletrans_vars.def"
    defaults_done = true;
  }
#include "cabletrans_vars_end.h"
#undef CT_PARAM_GROUP_START
#undef CT_PARAM_GROUP_STOP
#undef CT_LOG_GROUP_START
#undef CT_LOG_GROUP_STOP
  s_params.dt = 1.0f / CT_RATE;
  /* called on every switch to this controller: start without memory (integrals, warm start,
     the payload's velocity) */
  ct_reset(&s_state);
  ct_track_reset(&s_payload);
}

bool controllerOutOfTreeTest(void)
{
  return true;
}

static void set_vec(ct_vec3 *v, float x, float y, float z)
{
  v->x = x;
  v->y = y;
  v->z = z;
}

/* read_payload and read_setpoint stay out of line: their locals would otherwise widen the
   frame of controllerOutOfTree, which is on the stabilizer task's deepest stack chain */
/* a rigid payload's newest pose into the track, and its reference attitude */
__attribute__((noinline)) static void read_rigid_payload(ct_input *in)
{
  float pose[7], reference[7];
  uint32_t tick, count;
  taskENTER_CRITICAL();
  memcpy(pose, s_app_pose, sizeof(pose));
  memcpy(reference, s_app_reference, sizeof(reference));
  tick = s_app_pose_tick;
  count = s_app_pose_count;
  taskEXIT_CRITICAL();
  if (count != 0 && (s_payload.count == 0 || count != s_pose_count)) { /* new, or the track was reset */
    const float dt = s_payload.count > 0 ? (float)(tick - s_payload_tick) / (float)configTICK_RATE_HZ : 0.0f;
    ct_vec3 position;
    set_vec(&position, pose[0], pose[1], pose[2]);
    const ct_quat attitude = {pose[3], pose[4], pose[5], pose[6]};
    ct_track_update_pose(&s_payload, s_params.payload_velocity_alpha, position, attitude, dt);
    s_payload_tick = tick;
    s_pose_count = count;
  }
  in->payload_attitude = s_payload.attitude;
  in->payload_body_rate = s_payload.body_rate;
  const ct_quat target = {reference[0], reference[1], reference[2], reference[3]};
  in->ref_attitude = target;
  set_vec(&in->ref_body_rate, reference[4], reference[5], reference[6]);
}

__attribute__((noinline)) static void read_payload(void)
{
  const peerLocalizationOtherPosition_t *p = ct_glue_ctrlTeam_payloadId
      ? peerLocalizationGetPositionByID(ct_glue_ctrlTeam_payloadId) : NULL;
  if (p == NULL || (s_payload.count > 0 && p->pos.timestamp == s_payload_tick)) {
    return; /* nothing new: the track keeps its last position and velocity */
  }
  const float dt = (float)(p->pos.timestamp - s_payload_tick) / (float)configTICK_RATE_HZ;
  ct_vec3 position;
  set_vec(&position, p->pos.x, p->pos.y, p->pos.z);
  ct_track_update(&s_payload, s_params.payload_velocity_alpha, position, dt);
  s_payload_tick = p->pos.timestamp;
}

__attribute__((noinline)) static void read_setpoint(const setpoint_t *setpoint)
{
  ct_setpoint *sp = &s_setpoint;
  sp->mode_x = setpoint->mode.x;
  sp->mode_y = setpoint->mode.y;
  sp->mode_z = setpoint->mode.z;
  sp->mode_roll = setpoint->mode.roll;
  sp->mode_pitch = setpoint->mode.pitch;
  sp->mode_yaw = setpoint->mode.yaw;
  sp->mode_quat = setpoint->mode.quat;
  set_vec(&sp->position, setpoint->position.x, setpoint->position.y, setpoint->position.z);
  set_vec(&sp->velocity, setpoint->velocity.x, setpoint->velocity.y, setpoint->velocity.z);
  set_vec(&sp->acceleration, setpoint->acceleration.x, setpoint->acceleration.y, setpoint->acceleration.z);
  sp->roll = setpoint->attitude.roll;
  sp->pitch = setpoint->attitude.pitch;
  sp->yaw = setpoint->attitude.yaw;
  sp->yaw_rate = setpoint->attitudeRate.yaw;
  sp->quaternion.x = setpoint->attitudeQuaternion.x;
  sp->quaternion.y = setpoint->attitudeQuaternion.y;
  sp->quaternion.z = setpoint->attitudeQuaternion.z;
  sp->quaternion.w = setpoint->attitudeQuaternion.w;
  sp->thrust = setpoint->thrust;
  sp->velocity_body = setpoint->velocity_body;
}

void controllerOutOfTree(control_t *control, const setpoint_t *setpoint, const sensorData_t *sensors,
                         const state_t *state, const stabilizerStep_t stabilizerStep)
{
  if (!RATE_DO_EXECUTE(CT_RATE, stabilizerStep)) {
    return;
  }
  const uint64_t start = usecTimestamp();
  ct_input *in = &s_input;
  set_vec(&in->position, state->position.x, state->position.y, state->position.z);
  set_vec(&in->velocity, state->velocity.x, state->velocity.y, state->velocity.z);
  in->attitude.x = state->attitudeQuaternion.x;
  in->attitude.y = state->attitudeQuaternion.y;
  in->attitude.z = state->attitudeQuaternion.z;
  in->attitude.w = state->attitudeQuaternion.w;
  set_vec(&in->body_rate, sensors->gyro.x * DEG_TO_RAD, sensors->gyro.y * DEG_TO_RAD, sensors->gyro.z * DEG_TO_RAD);

  if (s_params.payload_type == CT_PAYLOAD_RIGID) {
    read_rigid_payload(in);
  } else {
    read_payload();
  }
  in->payload_position = s_payload.position;
  in->payload_velocity = s_payload.velocity;
  for (int k = 0; k < s_params.team_size && k < CT_MAX_ROBOTS; k++) {
    if (k == s_params.index) {
      in->team_positions[k] = in->position;
      continue;
    }
    const uint8_t id = *team_ids[k];
    const peerLocalizationOtherPosition_t *p = id ? peerLocalizationGetPositionByID(id) : NULL;
    if (p != NULL) {
      set_vec(&in->team_positions[k], p->pos.x, p->pos.y, p->pos.z);
    }
  }

  read_setpoint(setpoint);
  ct_setpoint_input(&s_params, &s_setpoint, in->payload_position, in);
  ct_payload_update(&s_params, &s_state, in, &s_output);

  control->controlMode = controlModeForceTorque;
  control->thrustSi = s_output.thrust;
  control->torqueX = s_output.torque.x;
  control->torqueY = s_output.torque.y;
  control->torqueZ = s_output.torque.z;
  ct_glue_ctOut_ticks++;
  ct_glue_ctOut_command = (uint8_t)in->command;
  ct_glue_ctrlPayload_qpUs = (float)(usecTimestamp() - start);
}

/* -- parameters and log variables: cabletrans_vars.def through the stock frameworks ---------
   Groups are dispatched by name, CT_PG_<group> / CT_LG_<group>: stock groups are the stock
   firmware's own and expand to nothing here. */
#define CT_ACCESS_RW 0
#define CT_ACCESS_RO PARAM_RONLY

#define CT_PG_stabilizer(x)
#define CT_PG_ctrlRobot(x) x
#define CT_PG_ctrlAtt(x) x
#define CT_PG_ctrlPos(x) x
#define CT_PG_ctrlPayload(x) x
#define CT_PG_ctrlQp(x) x
#define CT_PG_ctrlRigid(x) x
#define CT_PG_ctrlHyperplanes(x) x
#define CT_PG_ctrlTeam(x) x
#define CT_LG_stateEstimate(x)
#define CT_LG_ctrltarget(x)
#define CT_LG_pm(x)
#define CT_LG_motor(x)
#define CT_LG_supervisor(x)
#define CT_LG_ext_pos(x)
#define CT_LG_sitl(x)
#define CT_LG_ctOut(x) x
#define CT_LG_ctrlPayload(x) x

#define CT_PARAM_GROUP_START(group) CT_PG_##group(PARAM_GROUP_START(group))
#define CT_PARAM_GROUP_STOP(group) CT_PG_##group(PARAM_GROUP_STOP(group))
#define CT_PARAM(group, name, type, access, field, value, min, max, unit, meaning) \
  PARAM_ADD(PARAM_##type | CT_ACCESS_##access, name, &s_params.field)
#define CT_PARAM_STOCK(group, name, type, access, value, min, max, unit, meaning)
#define CT_PARAM_GLUE(group, name, type, access, value, min, max, unit, meaning) \
  PARAM_ADD(PARAM_##type | CT_ACCESS_##access, name, &ct_glue_##group##_##name)
#define CT_LOG_GROUP_START(group)
#define CT_LOG_GROUP_STOP(group)
#define CT_LOG(group, name, type, st, field, unit, meaning)
#define CT_LOG_GLUE(group, name, type, unit, meaning)
#define CT_LOG_STOCK(group, name, type, unit, meaning)
#define CT_LOG_SITL(group, name, type, unit, meaning)
#include "cabletrans_vars.def"
#include "cabletrans_vars_end.h"
#undef CT_PARAM_GROUP_START
#undef CT_PARAM_GROUP_STOP
#undef CT_LOG_GROUP_START
#undef CT_LOG_GROUP_STOP

#define CT_STRUCT_input s_input
#define CT_STRUCT_output s_output
#define CT_PARAM_GROUP_START(group)
#define CT_PARAM_GROUP_STOP(group)
#define CT_PARAM(group, name, type, access, field, value, min, max, unit, meaning)
#define CT_PARAM_STOCK(group, name, type, access, value, min, max, unit, meaning)
#define CT_PARAM_GLUE(group, name, type, access, value, min, max, unit, meaning)
#define CT_LOG_GROUP_START(group) CT_LG_##group(LOG_GROUP_START(group))
#define CT_LOG_GROUP_STOP(group) CT_LG_##group(LOG_GROUP_STOP(group))
#define CT_LOG(group, name, type, st, field, unit, meaning) LOG_ADD(LOG_##type, name, &CT_STRUCT_##st.field)
#define CT_LOG_GLUE(group, name, type, unit, meaning) LOG_ADD(LOG_##type, name, &ct_glue_##group##_##name)
#define CT_LOG_STOCK(group, name, type, unit, meaning)
#define CT_LOG_SITL(group, name, type, unit, meaning)
#include "cabletrans_vars.def"
