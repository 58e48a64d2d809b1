/* dcm: the worker's only door to DICOM files. DCMTK (C++, confined to dcm.cc) parses the file and
 * decodes RLE, JPEG and JPEG-LS through its codecs; OpenJPEG decodes JPEG 2000, which DCMTK's
 * free distribution cannot. Everything crosses this header as plain C: per file the attributes
 * series assembly needs and, on request, the decoded frames as raw stored integers.
 *
 * "Stored values" are the integers of the Pixel Data after masking to BitsStored (bits above
 * HighBit are dropped, as overlays may live there) and sign extension when PixelRepresentation is
 * 1. No Rescale, no MONOCHROME1 inversion and no windowing happen here: series.c applies them.
 * Only grayscale images (SamplesPerPixel 1, BitsAllocated 8, 16 or 32) are accepted. */
#ifndef DCM_H
#define DCM_H

#include <limits.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define DCM_NONE INT_MIN /* an integer attribute that is absent */

enum dcm_flags {
  DCM_READ_HEADER = 0, /* attributes only; the pixel data is not read into memory */
  DCM_READ_PIXELS = 1, /* also decode every frame into pixels */
};

struct dcm_file {
  char sop_uid[68];        /* SOPInstanceUID ("" when absent) */
  char series_uid[68];     /* SeriesInstanceUID */
  char study_uid[68];      /* StudyInstanceUID */
  char for_uid[68];        /* FrameOfReferenceUID */
  char tsuid[68];          /* transfer syntax of the file as read */
  char modality[20];       /* Modality, e.g. "CT" */
  char series_description[68]; /* SeriesDescription ("" when absent) */
  int series_number;       /* SeriesNumber or DCM_NONE */
  char image_type[96];     /* ImageType values joined with '\\' */
  char photometric[20];    /* PhotometricInterpretation, e.g. "MONOCHROME2" */
  int rows, cols;          /* Rows, Columns of one frame */
  int frames;              /* NumberOfFrames (1 when absent) */
  int bits_alloc, bits_stored, high_bit, pixel_rep; /* as the attributes */
  int has_ipp, has_iop, has_spacing;    /* whether the geometry attributes were present */
  double ipp[3];           /* ImagePositionPatient of the first frame (LPS mm) */
  double iop[6];           /* ImageOrientationPatient: row direction, then column direction */
  double pixel_spacing[2]; /* PixelSpacing: between rows (along columns), between columns */
  double slice_thickness;  /* SliceThickness, 0 when absent */
  double spacing_between;  /* SpacingBetweenSlices, 0 when absent */
  int has_rescale;         /* RescaleSlope/Intercept present */
  double slope, intercept; /* 1 and 0 when absent */
  char manufacturer[64];   /* Manufacturer */
  double philips_scale_slope; /* Philips private ScaleSlope (2005,100E) under the creator
                              "Philips MR Imaging DD 001" of a Philips file, > 0; else 0 */
  int has_window;          /* WindowCenter/Width present (first values) */
  double window_center, window_width;
  int instance_number;     /* InstanceNumber or DCM_NONE */
  int echo_number;         /* EchoNumbers or DCM_NONE */
  int acquisition_number;  /* AcquisitionNumber or DCM_NONE */
  int temporal_position;   /* TemporalPositionIdentifier or DCM_NONE */
  int mosaic_slices;       /* Siemens (0019,100A) NumberOfImagesInMosaic when ImageType has MOSAIC, else 0 */
  int has_csa_normal;      /* Siemens CSA SliceNormalVector found */
  double csa_normal[3];    /* that vector (LPS) */
  double *frame_ipp;       /* owned: 3*frames per-frame positions (enhanced multi-frame), or NULL */
  double *frame_slope;     /* owned: per-frame RescaleSlope (enhanced multi-frame), or NULL */
  double *frame_intercept; /* owned: per-frame RescaleIntercept, with frame_slope */
  int32_t *pixels;         /* owned: frames*rows*cols stored values, frame-major then row-major;
                              NULL unless DCM_READ_PIXELS */
};

/* Reads one file. flags: DCM_READ_HEADER or DCM_READ_PIXELS. *out is filled (free with
 * dcm_file_free, also after an error). Returns 0 or TP_ENOENT, TP_EIO, TP_ENOTDICOM, TP_EMISSING,
 * TP_ENOTSUP (colour, 1-bit), TP_ETSYNTAX, TP_EDECODE, TP_EPIXEL, TP_ENOMEM; err says why. */
int dcm_read_file(const char *path, int flags, struct dcm_file *out, char *err, size_t errlen);
/* Two steps, for series assembly: dcm_open reads the attributes (as DCM_READ_HEADER) and keeps a
 * small handle (Image Pixel attributes and a lazy Pixel Data, not the whole header); dcm_decode
 * later fills f->pixels (replacing any) without parsing the file again. A handle is used by one
 * thread at a time; different handles may be decoded concurrently. *h is NULL after an error;
 * dcm_close(NULL) is a no-op. Same return codes as dcm_read_file. */
struct dcm_handle;
int dcm_open(const char *path, struct dcm_file *out, struct dcm_handle **h, char *err, size_t errlen);
int dcm_decode(struct dcm_handle *h, struct dcm_file *f, char *err, size_t errlen);
void dcm_close(struct dcm_handle *h);

/* Threads one JPEG 2000 decode may use (OpenJPEG decodes code-blocks in parallel; the samples are
 * the same): 1 by default. For one large image at a time instead of several images at once,
 * which holds one image's decoder memory instead of one per thread. Process-wide. */
void dcm_set_j2k_threads(int n);

/* The same from memory (the fuzz harness; a Part 10 file or a bare dataset). buf is borrowed. */
int dcm_read_mem(const void *buf, size_t len, int flags, struct dcm_file *out, char *err, size_t errlen);
/* Frees what dcm_read_* allocated; a zeroed or NULL struct is a no-op. */
void dcm_file_free(struct dcm_file *f);

#ifdef __cplusplus
}
#endif

#endif
