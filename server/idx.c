/* idx: dispatch to the backend (see idx.h). */
#include "idx.h"

#include "tp_err.h"

int idx_put(struct idx *ix, const struct idx_instance *in, enum idx_put_mode mode, char *err, size_t errlen)
{
  return ix->ops->put(ix, in, mode, NULL, NULL, NULL, err, errlen);
}

int idx_put_overlap(struct idx *ix, const struct idx_instance *in, enum idx_put_mode mode, int (*overlap)(void *),
                    void *arg, int *overlap_rc, char *err, size_t errlen)
{
  return ix->ops->put(ix, in, mode, overlap, arg, overlap_rc, err, errlen);
}

int idx_remove(struct idx *ix, const char *sop_uid) { return ix->ops->remove(ix, sop_uid); }

int idx_find(struct idx *ix, const char *sop_uid, struct idx_found *out)
{
  return ix->ops->find(ix, sop_uid, out);
}

int idx_counts(struct idx *ix, struct idx_counts *out) { return ix->ops->counts(ix, out); }

int idx_sweep(struct idx *ix, double now, double stable_age_s, struct idx_stable **out, size_t *n)
{
  return ix->ops->sweep(ix, now, stable_age_s, out, n);
}

int idx_newest(struct idx *ix, double *received_at) { return ix->ops->newest(ix, received_at); }

int idx_each_since(struct idx *ix, double since, long limit, idx_row_cb cb, void *arg)
{
  return ix->ops->each_since(ix, since, limit, cb, arg);
}

int idx_schema_from(struct idx *ix) { return ix->ops->schema_from ? ix->ops->schema_from(ix) : 0; }

int idx_status(struct idx *ix, char *msg, size_t msglen)
{
  if (msg && msglen) *msg = 0;
  return ix->ops->status ? ix->ops->status(ix, msg, msglen) : 0;
}

int idx_set_file(struct idx *ix, const char *sop_uid, int64_t size, const char *hash)
{
  return ix->ops->set_file(ix, sop_uid, size, hash);
}

int idx_series_get(struct idx *ix, const char *series_uid, struct idx_series *out)
{
  return ix->ops->series_get ? ix->ops->series_get(ix, series_uid, out) : TP_ENOTSUP;
}

int idx_series_files(struct idx *ix, const char *series_uid, int (*cb)(void *arg, const char *path), void *arg)
{
  return ix->ops->series_files ? ix->ops->series_files(ix, series_uid, cb, arg) : TP_ENOTSUP;
}

int idx_query_studies(struct idx *ix, const struct idx_study_query *q, idx_study_cb cb, void *arg, int64_t *total)
{
  return ix->ops->query_studies ? ix->ops->query_studies(ix, q, cb, arg, total) : TP_ENOTSUP;
}

int idx_study_get(struct idx *ix, const char *study_uid, struct idx_study *out)
{
  return ix->ops->study_get ? ix->ops->study_get(ix, study_uid, out) : TP_ENOTSUP;
}

int idx_study_series(struct idx *ix, const char *study_uid, idx_series_cb cb, void *arg)
{
  return ix->ops->study_series ? ix->ops->study_series(ix, study_uid, cb, arg) : TP_ENOTSUP;
}

int idx_series_instances(struct idx *ix, const char *series_uid, long limit, long offset, idx_inst_cb cb, void *arg,
                         int64_t *total)
{
  return ix->ops->series_instances ? ix->ops->series_instances(ix, series_uid, limit, offset, cb, arg, total)
                                   : TP_ENOTSUP;
}

int idx_instance_get(struct idx *ix, const char *sop_uid, struct idx_inst *out)
{
  return ix->ops->instance_get ? ix->ops->instance_get(ix, sop_uid, out) : TP_ENOTSUP;
}

int idx_generation(struct idx *ix, uint64_t *out)
{
  return ix->ops->generation ? ix->ops->generation(ix, out) : TP_ENOTSUP;
}

void idx_close(struct idx *ix)
{
  if (ix) ix->ops->close(ix);
}
