/* libFuzzer harness over the worker's DICOM reader (worker/dicom/dcm.cc, dcm.h): any byte string
 * is parsed as a Part 10 file or bare dataset, its attributes read and every frame decoded
 * (native, RLE, JPEG, JPEG-LS through DCMTK; JPEG 2000 through OpenJPEG). The reader must return
 * 0 or a negative TP_E* code, never crash, leak or read out of bounds; on success the decoded
 * frames must be exactly rows x columns x frames values. Built and run by tests/fuzz/run.sh. */
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "dcm.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
  struct dcm_file f;
  char err[512];
  int rc = dcm_read_mem(data, size, DCM_READ_PIXELS, &f, err, sizeof err);
  if (rc > 0) abort();
  if (rc == 0) {
    if (!f.pixels || f.rows <= 0 || f.cols <= 0 || f.frames <= 0) abort();
    /* touch every value: ASan catches a short allocation */
    volatile int64_t s = 0;
    size_t n = (size_t)f.rows * (size_t)f.cols * (size_t)f.frames;
    for (size_t i = 0; i < n; i++) s += f.pixels[i];
    (void)s;
  }
  dcm_file_free(&f);
  return 0;
}
