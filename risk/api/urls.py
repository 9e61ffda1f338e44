"""API routes (docs/risk-design.md)."""

from rest_framework.routers import DefaultRouter

from . import views
from .authentication import ApiRootView

router = DefaultRouter()
router.APIRootView = ApiRootView
router.register("sites", views.SiteViewSet, basename="site")
router.register("sections", views.TrailSectionViewSet, basename="section")
router.register("fences", views.FenceViewSet, basename="fence")
router.register("sources", views.SourceAreaViewSet, basename="source")
router.register("analyses", views.AnalysisViewSet, basename="analysis")
router.register("scenarios", views.ScenarioViewSet, basename="scenario")

urlpatterns = router.urls
