//! The adjacency types of the external graph, one module per knowledge source (stacking order:
//! [`crate::build::external_edge_types`]):
//!
//! | module | types | slots |
//! |---|---|---|
//! | [`visual_genome`] | subject→object, object→subject, subject-of, object-of, predicate-has-subject/object | `obj_obj[0..2]`, `obj_pred`, `pred_obj` |
//! | [`conceptnet`] | RelatedTo, with the WordNet fallback for classes ConceptNet misses | `obj_obj[2]` |
//! | [`predicate_category`] | the hand-made predicate categories | `pred_pred[0]` |
//! | [`wordnet`] | Wu-Palmer similarity of the predicates' synsets | `pred_pred[1]` |
//!
//! The dump parsers they read with are the crate's top-level [`crate::vg`], [`crate::conceptnet`]
//! and [`crate::wordnet`].

pub mod conceptnet;
pub mod predicate_category;
pub mod visual_genome;
pub mod wordnet;
