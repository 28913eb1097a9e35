/* Small fixed-size float math for the controller: 3-vectors, row-major 3x3 matrices. */
#ifndef CT_MATH_H
#define CT_MATH_H

#include <math.h>

#include "cabletrans.h"

typedef struct { float m[9]; } ct_mat3; /* row major */

/* a function kept out of line, so that its frame is on the stack only while it runs: what
   only a rigid payload needs stays off the point mass's deepest chain */
#if defined(__GNUC__)
#define CT_OUT_OF_LINE __attribute__((noinline))
#else
#define CT_OUT_OF_LINE
#endif

static inline ct_vec3 v3(float x, float y, float z) { ct_vec3 r = {x, y, z}; return r; }
static inline ct_vec3 vadd(ct_vec3 a, ct_vec3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline ct_vec3 vsub(ct_vec3 a, ct_vec3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline ct_vec3 vscale(float s, ct_vec3 a) { return v3(s * a.x, s * a.y, s * a.z); }
static inline ct_vec3 vmul(ct_vec3 a, ct_vec3 b) { return v3(a.x * b.x, a.y * b.y, a.z * b.z); }
static inline float vdot(ct_vec3 a, ct_vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline ct_vec3 vcross(ct_vec3 a, ct_vec3 b) {
  return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
static inline float vnorm(ct_vec3 a) { return sqrtf(vdot(a, a)); }
static inline ct_vec3 vnormalize(ct_vec3 a) { return vscale(1.0f / vnorm(a), a); }

static inline ct_mat3 quat_to_mat(ct_quat q) {
  float xx = q.x * q.x, yy = q.y * q.y, zz = q.z * q.z;
  float xy = q.x * q.y, xz = q.x * q.z, yz = q.y * q.z;
  float wx = q.w * q.x, wy = q.w * q.y, wz = q.w * q.z;
  ct_mat3 r = {{1.0f - 2.0f * (yy + zz), 2.0f * (xy - wz), 2.0f * (xz + wy),
                2.0f * (xy + wz), 1.0f - 2.0f * (xx + zz), 2.0f * (yz - wx),
                2.0f * (xz - wy), 2.0f * (yz + wx), 1.0f - 2.0f * (xx + yy)}};
  return r;
}

static inline ct_mat3 mat_from_columns(ct_vec3 c0, ct_vec3 c1, ct_vec3 c2) {
  ct_mat3 r = {{c0.x, c1.x, c2.x, c0.y, c1.y, c2.y, c0.z, c1.z, c2.z}};
  return r;
}

/* m x and m^T x for a row-major 3 x 3 m */
static inline ct_vec3 mat_vec(const float *m, ct_vec3 x) {
  return v3(m[0] * x.x + m[1] * x.y + m[2] * x.z, m[3] * x.x + m[4] * x.y + m[5] * x.z,
            m[6] * x.x + m[7] * x.y + m[8] * x.z);
}

static inline ct_vec3 mat_t_vec(const float *m, ct_vec3 x) {
  return v3(m[0] * x.x + m[3] * x.y + m[6] * x.z, m[1] * x.x + m[4] * x.y + m[7] * x.z,
            m[2] * x.x + m[5] * x.y + m[8] * x.z);
}

/* a^T b */
static inline ct_mat3 mat_t_mat(const ct_mat3 *a, const ct_mat3 *b) {
  ct_mat3 r;
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      r.m[3 * i + j] = a->m[i] * b->m[j] + a->m[3 + i] * b->m[3 + j] + a->m[6 + i] * b->m[6 + j];
  return r;
}

/* Shepperd's method, w >= 0 */
static inline ct_quat mat_to_quat(const ct_mat3 *r) {
  const float *m = r->m;
  float trace = m[0] + m[4] + m[8];
  ct_quat q;
  if (trace > 0.0f) {
    float s = 2.0f * sqrtf(trace + 1.0f);
    q.x = (m[7] - m[5]) / s; q.y = (m[2] - m[6]) / s; q.z = (m[3] - m[1]) / s; q.w = 0.25f * s;
  } else if (m[0] > m[4] && m[0] > m[8]) {
    float s = 2.0f * sqrtf(1.0f + m[0] - m[4] - m[8]);
    q.x = 0.25f * s; q.y = (m[1] + m[3]) / s; q.z = (m[2] + m[6]) / s; q.w = (m[7] - m[5]) / s;
  } else if (m[4] > m[8]) {
    float s = 2.0f * sqrtf(1.0f + m[4] - m[0] - m[8]);
    q.x = (m[1] + m[3]) / s; q.y = 0.25f * s; q.z = (m[5] + m[7]) / s; q.w = (m[2] - m[6]) / s;
  } else {
    float s = 2.0f * sqrtf(1.0f + m[8] - m[0] - m[4]);
    q.x = (m[2] + m[6]) / s; q.y = (m[5] + m[7]) / s; q.z = 0.25f * s; q.w = (m[3] - m[1]) / s;
  }
  if (q.w < 0.0f) { q.x = -q.x; q.y = -q.y; q.z = -q.z; q.w = -q.w; }
  return q;
}

#endif
